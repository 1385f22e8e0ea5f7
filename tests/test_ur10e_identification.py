"""End-to-end identification on the real UR10e data (skipped when the shared data is absent, fails under CI=true)."""

from __future__ import annotations

import re

import numpy as np

from benchmark.ur10e_identification import STATED_PAYLOAD_KG, identification_files, run
from identification.parameters import N_INERTIAL


def test_ur10e_lmi_beats_the_vendor_model_on_validation(ur10e_dir, tmp_path, logs):
    files = identification_files(ur10e_dir)
    assert len(files) >= 10
    assert not any(re.search(r"(?<!un)load", f.name, flags=re.IGNORECASE) for f in files)  # loaded runs left out
    # a subset keeps the test quick: the three longest unloaded excitation runs
    subset = [f for f in files if "50sec" in f.name or "40sec" in f.name]
    res = run(ur10e_dir, gains="controller", files=subset, payload_crosscheck=False,
              variants=(("OLS", "ols", "viscous_coulomb"), ("LMI + viscous/Coulomb", "lmi", "viscous_coulomb")))
    lmi, vendor, ols = (res["models"][k] for k in ("LMI + viscous/Coulomb", "vendor tau_des", "OLS"))
    # identified friction-aware model: far better than the vendor's friction-free model on every joint
    assert np.all(np.array(lmi["all"]["rmse"]) < np.array(vendor["all"]["rmse"]))
    assert sum(lmi["all"]["rmse"]) < 0.6 * sum(vendor["all"]["rmse"])
    # and sane in absolute terms on the gravity-loaded joints 2-3 (relative error RMSE / RMS torque)
    assert max(lmi["moving"]["nrms_pct"][1:3]) < 15.0
    # physical consistency costs (almost) no fit
    assert sum(lmi["all"]["rmse"]) < 1.05 * sum(ols["all"]["rmse"])
    model = res["_models"]["LMI + viscous/Coulomb"]
    assert np.all(model.min_pseudo_inertia_eigs() >= -1e-9)
    masses = model.standard_params()[::N_INERTIAL]
    assert np.all(masses > 0) and 15.0 < masses.sum() < 50.0  # URDF total arm mass 28.7 kg
    assert np.all(model.friction_coeffs[:, :2] >= 0)
    model.to_urdf(tmp_path / "ur10e_identified.urdf")
    assert (tmp_path / "ur10e_identified.urdf").stat().st_size > 0
    # payload from the 14-harmonic pair, both gain sets: close to the stated 2.805 kg, and the gain set matters
    pay = res["payload"]
    for name in ("drvGains", "controller"):
        assert abs(pay[name]["mass_kg"] - STATED_PAYLOAD_KG) < 0.15 * STATED_PAYLOAD_KG, pay
    assert pay["controller"]["mass_kg"] > pay["drvGains"]["mass_kg"]  # controller gains are 12-20 % higher
    assert any("payload" in line for line in logs) and any("RMSE" in line for line in logs)
