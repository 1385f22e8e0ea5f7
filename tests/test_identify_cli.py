"""``python -m benchmark identify`` (benchmark.identify_cli) on the example folder's files: the prior row, LMI below
it on validation, the identified URDF; every bad input one ``error:`` line with exit status 2; identify-ur10e."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.example_folder import generate
from benchmark.identify_cli import cli_main


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    return generate(tmp_path_factory.mktemp("example") / "panda_example")


def base_args(folder: Path) -> list[str]:
    return ["--urdf", str(folder / "panda.urdf"), "--train", str(folder / "ident_a.csv"), str(folder / "ident_b.csv"),
            "--validate", str(folder / "validation.parquet"), "--cutoff-hz", "5"]


def test_lmi_beats_the_prior_and_writes_the_identified_urdf(example, tmp_path, capsys):
    from identification.urdf import from_urdf

    out, js = tmp_path / "identified.urdf", tmp_path / "res.json"
    assert cli_main(base_args(example) + ["--method", "lmi", "ols", "--out", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "prior (URDF)" in text and "LMI + viscous_coulomb" in text and "OLS + viscous_coulomb" in text
    assert " j7 " in text and " j8 " not in text and "identified URDF (LMI + viscous_coulomb)" in text
    res = json.loads(js.read_text())
    prior, lmi = res["models"]["prior (URDF)"]["all"], res["models"]["LMI + viscous_coulomb"]["all"]
    assert len(lmi["rmse"]) == len(lmi["nrms_pct"]) == 7
    assert lmi["rel_pct"] < 0.5 * prior["rel_pct"]  # 2.5 % vs 10.9 % on the example
    noise = res["models"]["tau_true (file columns)"]["all"]["rel_pct"]  # the noise floor of the simulation
    assert noise <= lmi["rel_pct"] < noise + 0.5
    # the written URDF: original link names, identified friction; as a prior it scores what the LMI model did
    ident = from_urdf(out)
    assert ident.n == 7 and ident.link_names[1] == "panda_link1" and np.all(ident.viscous > 0.05)
    js2 = tmp_path / "res2.json"
    args = base_args(example)
    args[1] = str(out)
    assert cli_main(args + ["--method", "ols", "--json", str(js2)]) == 0
    again = json.loads(js2.read_text())["models"]["prior (URDF)"]["all"]["rel_pct"]
    assert again < lmi["rel_pct"] + 0.3


def test_default_variants_and_moving_table(example, capsys):
    assert cli_main(base_args(example) + ["--moving"]) == 0
    text = capsys.readouterr().out
    for label in ("prior (URDF)", "OLS + viscous/Coulomb", "WLS + viscous/Coulomb", "LMI + viscous/Coulomb",
                  "LMI + cubic", "LMI + Stribeck"):
        assert text.count(label) >= 2, label  # the all-samples and the moving-samples table
    assert "moving samples only" in text and "Butterworth order 2 at 5 Hz" in text


def _truncated(folder: Path, tmp: Path) -> Path:
    p = tmp / "truncated.csv"
    lines = (folder / "ident_a.csv").read_text().splitlines()
    lines[5] = ",".join(lines[5].split(",")[:10])
    p.write_text("\n".join(lines) + "\n")
    return p


def _six_joints(folder: Path, tmp: Path) -> Path:
    p = tmp / "six.csv"
    df = pd.read_csv(folder / "ident_a.csv")
    df.drop(columns=[c for c in df.columns if c.endswith("7") and c != "t"]).to_csv(p, index=False)
    return p


def _current_only(folder: Path, tmp: Path) -> Path:
    p = tmp / "current.csv"
    df = pd.read_csv(folder / "ident_a.csv")
    df = df.rename(columns={f"tau{j}": f"i{j}" for j in range(1, 8)})
    df.to_csv(p, index=False)
    return p


BAD = [
    ("missing train file", lambda f, t: ["--train", str(t / "nope.csv")], r"not found: .*nope.csv"),
    ("truncated row", lambda f, t: ["--train", str(_truncated(f, t))], r"truncated.csv.*row 6.*truncated row"),
    ("wrong column count", lambda f, t: ["--train", str(_six_joints(f, t))],
     r"six.csv: torque columns incomplete: .*\['tau7'\] missing for the 7 joints of robot 'panda'"),
    ("current without gains", lambda f, t: ["--train", str(_current_only(f, t))],
     r"current.csv: holds motor current .* no drive gains .*--gains"),
    ("gain count", lambda f, t: ["--gains", "1", "2"], r"--gains: 2 values given, .*panda.urdf has 7 joints"),
    ("missing urdf", lambda f, t: ["--urdf", str(t / "none.urdf")], r"URDF file not found: .*none.urdf"),
    ("cut-off past Nyquist", lambda f, t: ["--cutoff-hz", "30"],
     r"ident_a.csv: acceleration filter: cut-off 30.0 Hz must lie in \(0, fs/2 = 25 Hz\)"),
    ("out without lmi", lambda f, t: ["--method", "ols", "--out", str(t / "x.urdf")], r"--out needs an LMI variant"),
    ("unknown lock", lambda f, t: ["--lock", "panda_joint9"], r"panda.urdf: lock_joints names 'panda_joint9'"),
]


@pytest.mark.parametrize("extra,match", [pytest.param(e, m, id=i) for i, e, m in BAD])
def test_bad_inputs_are_one_error_line_exit_2(example, tmp_path, capsys, extra, match):
    args = base_args(example)
    new = extra(example, tmp_path)
    for opt in new:  # an option given again replaces the default's values
        if opt.startswith("--") and opt in args:
            i = args.index(opt)
            j = i + 1
            while j < len(args) and not args[j].startswith("--"):
                j += 1
            del args[i:j]
    rc = cli_main(args + new)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("error: ") and "Traceback" not in err
    assert re.search(match, err), err


def test_bad_method_is_an_argparse_error(example, capsys):
    with pytest.raises(SystemExit) as info:
        cli_main(base_args(example) + ["--method", "svd"])
    assert info.value.code == 2
    assert "invalid choice: 'svd'" in capsys.readouterr().err


def test_identify_ur10e_is_the_identify_command_on_the_ur10e_files(ur10e_dir, tmp_path, capsys):
    from benchmark.ur10e_identification import cli_main as ur10e_main

    js = tmp_path / "ur.json"
    assert ur10e_main(["--root", str(ur10e_dir), "--gains", "controller", "--no-payload", "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "prior (URDF)" in text and "vendor tau_des" in text and "moving samples only" in text
    res = json.loads(js.read_text())["controller"]
    lmi, vendor = res["models"]["LMI + viscous/Coulomb"]["all"], res["models"]["vendor tau_des"]["all"]
    assert lmi["rel_pct"] < 0.5 * vendor["rel_pct"] and res["rotor_inertia"] is True
    assert ur10e_main(["--root", str(tmp_path / "absent")]) == 2
    assert "error: UR10e data folder not found" in capsys.readouterr().out
