"""Every option of ``run`` (and ``identify``'s output paths) checked up front: exit 2 with one ``error:`` line naming
the option, before any stage ran and before the output folder was locked or touched."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pytest

from benchmark import cli_checks, config
from benchmark.executors import available_cpus, ray_available
from benchmark.experiment import cli_main
from benchmark.identify_cli import cli_main as identify_main
from tests.conftest import require
from tests.test_run_integrity import TINY

SETS = sum((["--set", s] for s in TINY), [])


def _refused(args: list[str], out: Path, capsys, needle: str) -> str:
    rc = cli_main(["--profile", "quick", "--out", str(out), *args, *SETS])
    cap = capsys.readouterr()
    assert rc == 2, cap.out + cap.err
    assert needle in cap.err and cap.err.startswith("error:"), cap.err
    assert "== stage" not in cap.out  # no stage ran
    assert not (out / ".run.lock").exists() and not (out / "units").exists()  # nothing locked nor written
    return cap.err


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again when the block ends: connecting is refused


def test_cuda_without_a_gpu_is_refused(tmp_path, capsys) -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is visible here")
    err = _refused(["--device", "cuda"], tmp_path / "o", capsys, "--device cuda")
    assert "no CUDA GPU" in err


def test_unreachable_ray_address_is_refused(tmp_path, capsys) -> None:
    require(ray_available(), "ray is not installed (the [ray] extra: pip install -e '.[ray]')")
    port = _closed_port()
    err = _refused(["--executor", "ray", "--ray-address", f"127.0.0.1:{port}"], tmp_path / "o", capsys,
                   f"--ray-address 127.0.0.1:{port}")
    assert "not reachable" in err


def test_ray_address_check_has_a_timeout() -> None:
    require(ray_available(), "ray is not installed (the [ray] extra: pip install -e '.[ray]')")
    # a TEST-NET-1 address (RFC 5737): never routed, so the connect either times out or fails at once
    with pytest.raises(config.ConfigError, match="not reachable within 0.2 s"):
        cli_checks.check_ray("192.0.2.1:6379", timeout_s=0.2)
    with pytest.raises(config.ConfigError, match="host:port"):
        cli_checks.check_ray("127.0.0.1:port")


def test_ray_auto_needs_a_running_cluster(monkeypatch, tmp_path) -> None:
    require(ray_available(), "ray is not installed (the [ray] extra: pip install -e '.[ray]')")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(cli_checks.tempfile, "gettempdir", lambda: str(tmp_path))
    with pytest.raises(config.ConfigError, match="no running Ray cluster"):
        cli_checks.check_ray("auto")
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{_closed_port()}\n")
    with pytest.raises(config.ConfigError, match="from 'auto'"):
        cli_checks.check_ray("auto")


@pytest.mark.parametrize("n", ["0", "-1"])
def test_workers_below_one_are_refused(n, tmp_path, capsys) -> None:
    _refused(["--workers", n], tmp_path / "o", capsys, f"--workers {n}")


def test_workers_capped_at_the_cpus_with_a_log_line(logs) -> None:
    cpus = available_cpus()
    assert cli_checks.check_workers(999, "local", "") == cpus
    assert logs == [f"--workers 999: capped at {cpus} (the CPUs this process may use)"]
    assert cli_checks.check_workers(1, "local", "") == 1 and len(logs) == 1
    assert cli_checks.check_workers(999, "ray", "10.0.0.1:6379") == 999  # a cluster's CPUs


def test_unwritable_out_is_refused(tmp_path, capsys) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    err = _refused([], blocker / "out", capsys, "--out")
    assert "is not a folder" in err
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            assert "cannot write" in _refused([], ro / "out", capsys, "--out")
        finally:
            ro.chmod(0o755)


def test_identify_output_paths_checked_before_any_work(tmp_path, capsys) -> None:
    missing = tmp_path / "missing"
    base = ["--urdf", str(tmp_path / "r.urdf"), "--train", str(tmp_path / "a.csv"), "--validate",
            str(tmp_path / "b.csv")]
    for opt in ("--out", "--json"):
        rc = identify_main(base + [opt, str(missing / "x")])
        err = capsys.readouterr().err
        assert rc == 2 and f"{opt} {missing / 'x'}: the folder {missing} does not exist" in err, err
    rc = identify_main(base + ["--json", str(tmp_path)])
    assert rc == 2 and "is a folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    from benchmark.example_folder import generate

    return generate(tmp_path_factory.mktemp("example") / "panda_example")


def test_splits_are_checked_against_a_folder_datasets_own_names(example) -> None:
    own = [*json.loads((example / "dataset.json").read_text())["splits"]]
    ds = [f"dataset={json.dumps(str(example))}"]
    with pytest.raises(config.ConfigError, match="unknown: nope") as err:
        config.load("quick", None, ds + ['splits=["nope"]'])
    assert all(name in str(err.value) for name in own)
    if len(own) > 1:  # naming only some of them would be silently ignored: refused
        with pytest.raises(config.ConfigError, match="runs every split"):
            config.load("quick", None, ds + [f"splits={json.dumps(own[:1])}"])
    assert config.load("quick", None, ds + [f"splits={json.dumps(own[::-1])}"])  # all of them: accepted
    assert config.load("quick", None, ds)  # the default stands for all
