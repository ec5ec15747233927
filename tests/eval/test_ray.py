"""A tiny sweep on a local Ray instance (2 CPUs) gives exactly the serial results."""

import pytest

from sitcom_gym.eval import cli

ray = pytest.importorskip("ray")


def evaluate(argv):
    return cli.run(cli.parse_args(argv))


def _comparable(results):
    # everything but wall-clock timings is a function of the episode's spec
    return sorted(({k: v for k, v in r.items() if k != "timing"} for r in results), key=lambda r: str(r["spec"]))


def test_ray_sweep_equals_serial(tmp_path):
    argv = ["--tasks", "PutCarrotOnPlate", "--methods", "sitcom-envsim,random", "--policy", "random",
            "--num-candidates", "1,2", "--horizon", "2", "--episodes", "1", "--videos", "0", "--plots", "false"]
    serial = evaluate([*argv, "--out", str(tmp_path / "serial")])
    distributed = evaluate([*argv, "--out", str(tmp_path / "ray"), "--backend", "ray", "--num-cpus", "2"])
    assert len(serial["results"]) == 3 and serial["pending"] == 0
    assert _comparable(distributed["results"]) == _comparable(serial["results"])
    # the candidates differ between n=1 and n=2, so equality is not trivially all-equal
    hashes = {r["spec"]["num_candidates"]: r["actions_sha1"] for r in serial["results"]}
    assert hashes[1] != hashes[2]
    assert [r["label"] for r in distributed["rows"]] == [r["label"] for r in serial["rows"]]
