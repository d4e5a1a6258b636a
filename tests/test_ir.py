"""Graph IR: verify(), text form, the .snn file format and its failure modes."""

import json
import zipfile

import pytest

from snncompile.errors import SnnCompileError
from snncompile.ir import ops, serialize
from snncompile.ir.graph import Graph, GraphError
from snncompile.ir.lint import verify
from snncompile.ir.schedule import schedule
from tests.graphs import small_snn


def test_text_form_is_one_line_per_node_and_stable():
    graph = small_snn()
    lines = [line for line in graph.text().splitlines() if not line.startswith("#")]
    assert lines[0] == "obs = Input(n=6)"
    assert lines[2].startswith("lif1 = LIF(n=8, beta=0.95, threshold=1.0")
    assert lines[2].endswith("<- fc1")
    assert len(lines) == len(graph) and graph.text() == small_snn().text()


def test_schedule_holds_layer_1_loops_the_neurons_and_reads_out_once():
    plan = schedule(small_snn())
    assert plan.held == ("fc1",) and plan.cycle == ("lif1", "fc2", "lif2")
    assert plan.step == ("rate", "head", "action") and plan.readouts == ("rate",)
    assert plan.delayed == () and plan.loop_count == 5


def test_verify_rejects_a_shape_mismatch_naming_the_node():
    graph = small_snn()
    bad = graph.map_ops(lambda n, op: ops.Dense(op.weight[:, :-1], op.bias) if n == "fc2" else op)
    with pytest.raises(GraphError, match=r"fc2 = Dense\(7->8\) <- lif1: input 'lif1' has "
                                         r"size 8, the op takes 7"):
        verify(bad)


def test_verify_rejects_bad_lif_parameters_and_structure():
    with pytest.raises(ops.OpError, match="LIF: beta 1.5 outside"):
        ops.LIF(8, 1.5, 1.0)
    two_inputs = Graph()
    two_inputs.add("a", ops.Input(2))
    two_inputs.add("b", ops.Input(2))
    with pytest.raises(GraphError, match="exactly one input node"):
        verify(two_inputs)
    with pytest.raises(ValueError, match="reset must be one of"):
        ops.LIF(4, 0.9, 1.0, reset="soft")


def test_verify_rejects_a_zero_delay_cycle():
    graph = Graph()
    graph.add("x", ops.Input(2))
    graph.add("a", ops.ReLU(2), "x")
    graph.add("b", ops.ReLU(2), "a")
    graph.connect("b", "a")  # a loop with no delay element in it
    with pytest.raises(GraphError, match="cycle with no delay edge: a -> b -> a"):
        verify(graph)


def test_verify_rejects_a_stateful_node_after_the_readout():
    graph = Graph({"cycles": 2})
    graph.add("x", ops.Input(2))
    graph.add("l1", ops.LIF(2, 0.9, 1.0), "x")
    graph.add("rate", ops.RateReadout(2), "l1")
    graph.add("l2", ops.LIF(2, 0.9, 1.0), "rate")
    graph.add("y", ops.Output(2), "l2")
    with pytest.raises(GraphError, match="l2 = LIF.*before the RateReadout"):
        verify(graph)


def test_file_round_trip_is_bitwise(tmp_path):
    graph = small_snn()
    loaded = serialize.load(serialize.save(graph, tmp_path / "g.snn"))
    assert loaded.text() == graph.text() and loaded.attrs == graph.attrs
    assert all(ops.ops_equal(graph.op(n), loaded.op(n)) for n in graph.nodes())
    assert not (tmp_path / "g.snn.tmp").exists()


def _rewrite(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            result = edit(item, data)
            if result is not None:
                zout.writestr(item, result)


def _edit_json(fn):
    def edit(item, data):
        if item != "graph.json":
            return data
        doc = json.loads(data)
        fn(doc)
        return json.dumps(doc)
    return edit


@pytest.mark.parametrize("edit,message", [
    (_edit_json(lambda d: d.update(version=99)), "format version 99 is not supported"),
    (lambda item, data: None if item.endswith("fc2.weight.npy") else data,
     "node 'fc2': array 'weight' missing"),
    (_edit_json(lambda d: d["nodes"][1]["arrays"]["weight"].update(shape=[3, 3])),
     "node 'fc1': array 'weight' has shape"),
    (_edit_json(lambda d: d["nodes"][2].update(op="Conv")), "unknown op type 'Conv'"),
])
def test_broken_files_fail_cleanly(tmp_path, edit, message):
    good = serialize.save(small_snn(), tmp_path / "g.snn")
    _rewrite(good, tmp_path / "bad.snn", edit)
    with pytest.raises(SnnCompileError, match=message):
        serialize.load(tmp_path / "bad.snn")


def test_truncated_and_missing_files_fail_cleanly(tmp_path):
    good = serialize.save(small_snn(), tmp_path / "g.snn").read_bytes()
    (tmp_path / "cut.snn").write_bytes(good[: len(good) // 2])
    with pytest.raises(SnnCompileError, match="cut.snn: corrupt graph file"):
        serialize.load(tmp_path / "cut.snn")
    with pytest.raises(SnnCompileError, match="no such graph file"):
        serialize.load(tmp_path / "nope.snn")
