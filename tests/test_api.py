"""The public API (snncompile/api.py) and `snncompile verify`, on a user's own network: a
10-input, 2-output snnTorch network exported to NIR by snnTorch itself, imported with its cycle
count, compiled for loihi2 and cortex-m7 from a calibration file and compared open loop on
numpy-int, loihi and c (the oracle: numpy-int, the reference interpreter of the integer
semantics; the other backends must match it bit for bit)."""

import json

import numpy as np
import pytest

from snncompile import api
from snncompile.cli import main
from snncompile.errors import SnnCompileError

GOLDEN_GRAPH = "tests/golden/snn_c10_loihi2.v1.snn"


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    """mine.nir from snnTorch's export_to_nir, calibration and test observations."""
    pytest.importorskip("nirtorch", reason="snnTorch's NIR exporter needs the nirtorch package")
    import nir
    import snntorch
    import torch
    from snntorch.export_nir import export_to_nir

    torch.manual_seed(0)

    def lif(n):  # snnTorch's exporter needs per-neuron tensors and init_hidden modules
        return snntorch.Leaky(beta=torch.full((n,), 0.9), threshold=torch.ones(n),
                              init_hidden=True)

    net = torch.nn.Sequential(torch.nn.Linear(10, 32), lif(32), torch.nn.Linear(32, 2), lif(2))
    folder = tmp_path_factory.mktemp("own")
    nir.write(folder / "mine.nir", export_to_nir(net, torch.randn(1, 10), ignore_dims=[0]))
    rng = np.random.default_rng(0)
    np.save(folder / "calib.npy", rng.normal(0, 1, (500, 10)))
    np.save(folder / "obs.npy", rng.normal(0, 1, (200, 10)))
    return folder


def _import_and_compile(own) -> None:
    """The user's steps: nir import with the cycle count, compile from the calibration file."""
    assert main(["nir", "import", str(own / "mine.nir"), "--convention", "snntorch",
                 "--cycles", "5", "-o",
                 str(own / "mine.snn")]) == 0
    for target in ("loihi2", "cortex-m7"):
        assert main(["compile", str(own / "mine.snn"), "--target", target, "--calibration",
                     str(own / "calib.npy"), "-o", str(own / f"mine_{target}.snn")]) == 0


def test_an_own_network_compiles_from_a_calibration_file_and_agrees_on_every_backend(own,
                                                                                    capsys):
    from snncompile import backends

    _import_and_compile(own)
    capsys.readouterr()
    for target, compared in (("loihi2", ["chip", "c"]), ("cortex-m7", ["c"])):
        out = own / f"mine_{target}.snn"
        assert main(["verify", str(out), "--obs", str(own / "obs.npy"), "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["reference"] == "numpy-int" and list(report["backends"]) == compared
        assert report["verdict"] == "PASS" and report["observations"] == 200
        rates = backends.run("numpy-int", api.load_graph(out), np.load(own / "obs.npy")).outputs
        assert 0.05 < np.mean(rates != 0) < 0.95  # the outputs move: the check means something


def test_verify_fails_with_exit_1_when_outputs_differ(own, capsys):
    """numpy (float64) against the emitted C's float32 on the float graph: not bit-identical."""
    if not (own / "mine.snn").exists():
        _import_and_compile(own)
    assert main(["verify", str(own / "mine.snn"), "--obs", str(own / "obs.npy"), "--backends",
                 "numpy,c"]) == 1
    assert capsys.readouterr().out.strip().splitlines()[-1] == \
        "FAIL: outputs differ from numpy's (above)"


@pytest.mark.parametrize("args, message", [
    (["--backends", "c,c"], "give two or more distinct backends"),
    (["--backends", "numpy-int,gpu"], "give two or more distinct backends"),
])
def test_verify_refuses_bad_backends_in_one_line(tmp_path, capsys, args, message):
    np.save(tmp_path / "obs.npy", np.zeros((2, 20)))
    assert main(["verify", GOLDEN_GRAPH, "--obs", str(tmp_path / "obs.npy"), *args]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert message in line


def test_verify_refuses_observations_of_the_wrong_shape_or_kind(tmp_path, capsys):
    np.save(tmp_path / "short.npy", np.zeros((3, 4)))
    (tmp_path / "text.npy").write_text("not an array")
    assert main(["verify", GOLDEN_GRAPH, "--obs", str(tmp_path / "short.npy")]) == 2
    assert main(["verify", GOLDEN_GRAPH, "--obs", str(tmp_path / "text.npy")]) == 2
    first, second = capsys.readouterr().err.strip().splitlines()
    assert "observations must be a numeric array (observations, 20) or streams (streams, " \
        "timesteps, 20), got float64 (3, 4)" in first
    assert "not a .npy array" in second


def test_file_kind_reads_content_not_names(tmp_path):
    renamed = tmp_path / "graph.zip"
    renamed.write_bytes(open(GOLDEN_GRAPH, "rb").read())
    assert api.file_kind(renamed) == "graph"
    assert api.file_kind("examples/policies/snn_c10.zip") == "policy"
    (tmp_path / "notes.snn").write_text("hello")
    assert api.file_kind(tmp_path / "notes.snn") == "graph"  # the name is all there is
    with pytest.raises(SnnCompileError, match="no such policy file"):
        api.file_kind(tmp_path / "missing.zip")


def test_compile_graph_writes_graph_and_report_as_a_pair_and_checks_the_calibration(tmp_path):
    from snncompile.ir import serialize

    graph = api.load_graph("examples/policies/snn_c5.zip")
    with np.load("tests/golden/shipped_actions.npz") as data:
        obs = data["snn_c5/obs"]
    with pytest.raises(SnnCompileError, match=r"calibration: must be an array \(observations, "
                                              r"20\) or streams .*got shape \(4, 3\)"):
        api.compile_graph(graph, "loihi2", np.zeros((4, 3)))
    with pytest.raises(SnnCompileError, match="allow_approx=\\{'reset': 'zero'\\}"):
        api.compile_graph(graph, "loihi1", obs)
    int_graph, report = api.compile_graph(graph, "loihi2", obs, out=tmp_path / "c5.snn")
    assert serialize.load(tmp_path / "c5.snn").attrs["target"] == "loihi2"
    assert json.loads((tmp_path / "c5.report.json").read_text()) == json.loads(
        json.dumps(report))


def test_check_provenance_refuses_a_graph_of_another_policy():
    graph = api.load_graph("examples/policies/snn_c5.zip")
    api.check_provenance(graph, "examples/policies/snn_c5.zip")
    with pytest.raises(SnnCompileError, match="compiled from snn_c5.zip .* not from "
                                              "examples/policies/snn_c10.zip"):
        api.check_provenance(graph, "examples/policies/snn_c10.zip")


def test_result_cost_prices_a_loihi_result_as_the_controller_does():
    """Oracle: the closed-loop controller's report on the same observations (its own path
    through the counters); both from the same Simulator semantics, so equal to rounding."""
    from snncompile import backends
    from snncompile.ir import serialize

    graph = serialize.load(GOLDEN_GRAPH)
    with np.load("tests/golden/shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:30]
    result = backends.run("loihi", graph, obs)
    cost = api.result_cost(graph, result, "sanafe")
    expected = api.chip_cost(graph, obs, table="sanafe")
    assert cost["energy"]["table"] == "sanafe"
    assert cost["energy_per_inference_j"] == pytest.approx(expected["energy_per_inference_j"])
    assert cost["latency_per_inference_s"] == pytest.approx(expected["latency_per_inference_s"])
    with pytest.raises(SnnCompileError, match="no chip counters"):
        api.result_cost(graph, backends.run("numpy-int", graph, obs))
