"""The UR10e recordings as a dataset plugin: MEASURED data (see :mod:`benchmark.data.ur10e` and its PROVENANCE).

One split: the unloaded excitation runs train (the last 20 % of each is validation), the point-to-point validation
trajectory is the test clip; every ``ur10e.decimate``-th sample (100 Hz / 4 = 25 Hz by default).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from benchmark.config import ConfigError, config_hash
from benchmark.datasets.base import Dataset
from benchmark.store import atomic_write_json

SPLIT = "ur10e_ptp_validation"


class UR10eDataset(Dataset):
    name = "ur10e"
    simulated = False
    config_section = "ur10e"

    @property
    def label(self) -> str:
        return "MEASURED data (UR10e)"

    def root(self, cfg: dict) -> Path:
        from benchmark.data.ur10e import default_root

        return Path(cfg["ur10e"]["root"]) if cfg["ur10e"]["root"] else default_root()

    def gains(self, cfg: dict):
        from benchmark.data.ur10e import GAIN_SETS

        return GAIN_SETS[cfg["ur10e"]["gains"]]

    def check_config(self, cfg: dict) -> None:
        from benchmark.data.ur10e import GAIN_SETS

        u = cfg["ur10e"]
        if u["gains"] not in GAIN_SETS:
            raise ConfigError(f"config key 'ur10e.gains' = {u['gains']!r}; expected one of {sorted(GAIN_SETS)}")
        if not isinstance(u["decimate"], int) or isinstance(u["decimate"], bool) or u["decimate"] < 1:
            raise ConfigError(f"config key 'ur10e.decimate' = {u['decimate']!r}; expected an integer >= 1")

    def robot(self, cfg: dict):
        from identification.robot import from_urdf

        return from_urdf(self.root(cfg) / "ur10e.urdf", drive_gain=self.gains(cfg), name="ur10e")

    def split_names(self, cfg: dict) -> list[str]:
        return [SPLIT]

    def split_title(self, name: str) -> tuple[str, str]:
        return "", "UR10e point-to-point validation trajectory"

    def rate_hz(self, cfg: dict) -> float:
        return 100.0 / int(cfg["ur10e"]["decimate"])

    def load(self, cfg: dict, scale: float, log=print) -> tuple[dict, str]:
        from benchmark.data.splits import Split, train_validation
        from benchmark.data.ur10e import load_ur10e_csv_report
        from benchmark.ur10e_identification import VALIDATION_FILE, identification_files

        root = self.root(cfg)
        if not root.is_dir():
            raise FileNotFoundError(f"UR10e data folder not found: {root} (see README 'Real data')")
        gains = self.gains(cfg)
        step = int(cfg["ur10e"]["decimate"])

        def one(p: Path, role: str):
            clip, report = load_ur10e_csv_report(p, repair=True, gains=gains)
            if report.dropped_rows:
                log(str(report))
            sl = slice(0, None, step)
            return replace(clip, t=clip.t[sl], q=clip.q[sl], qd=clip.qd[sl], current=clip.current[sl],
                           tau=clip.tau[sl], extra={k: v[sl] for k, v in clip.extra.items()},
                           meta=replace(clip.meta, role=role))

        picked = [one(p, "train") for p in identification_files(root)]
        train, val = train_validation(picked, "block", 0.2)
        test = [one(root / VALIDATION_FILE, "test")]
        split = Split(name=SPLIT, train=train, val=val, test=test, val_mode="block",
                      rule=f"UR10e (MEASURED): unloaded excitation runs -> ptp validation, every {step}th sample",
                      picked_train=[c.meta.name for c in picked])
        log(split.describe())
        return {SPLIT: split}, config_hash({"ur10e": cfg["ur10e"], "root": str(root.resolve())})

    def identification(self, runner) -> dict:
        from benchmark.ur10e_identification import format_table, run

        cfg = runner.cfg
        res = run(root=self.root(cfg), gains=cfg["ur10e"]["gains"], log=runner.log)
        res.pop("_models", None)
        validation = {k: {"rmse": v["all"]["rmse"], "rel_rmse_pct": v["all"]["rel_pct"]}
                      for k, v in res["models"].items()}
        text = "MEASURED data (UR10e).\n" + format_table(res)
        if "payload" in res:
            text += "\n" + "\n".join(f"payload ({k} gains): {v['mass_kg']:.3f} +- {v['mass_se_kg']:.3f} kg "
                                     f"(stated 2.805 kg, {v['error_pct']:+.1f}%)" for k, v in res["payload"].items())
        out = {"title": "UR10e identification (MEASURED)", "text": text, "validation": validation}
        atomic_write_json(runner.out / "identification.json", {**out, "raw": res})
        return out
