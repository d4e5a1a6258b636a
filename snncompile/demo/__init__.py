"""`snncompile demo`: does it still fly, how fast, at what energy, against the ANN? Every shipped
policy on every backend and target, one table (report/report.md, report.json) and pictures."""
