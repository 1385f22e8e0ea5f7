"""The settings models (benchmark.config_schema): the loaded configuration of every profile is the same dict as before
the models (same keys, order, values and types, so the same unit-cache hash), the README is the generated text, and
every bad value is refused with a message naming the key and what is expected."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from benchmark import config
from benchmark import config_schema as settings
from benchmark.errors import ConfigError

REFERENCE = Path(__file__).parent / "reference" / "config_profiles.json"
README = Path(config.PROFILE_DIR) / "README.md"


@pytest.mark.parametrize("case", sorted(json.loads(REFERENCE.read_text())))
def test_loaded_config_is_the_reference_dict(case: str) -> None:
    """Oracle: ``config.load`` outputs captured from the hand-written validation, before the models existed."""
    ref = json.loads(REFERENCE.read_text())[case]
    cfg = config.load(ref["profile"], None, ref["overrides"])
    assert json.dumps(cfg) == json.dumps(ref["config"])  # keys, their order, values, int vs float
    assert config.config_hash(cfg) == ref["config_hash"]


def test_every_profile_loads_and_the_defaults_are_the_paper_profile() -> None:
    for name in config.profiles():
        assert config.load(name)["profile"] == name
    paper = config.load("paper")
    assert json.dumps(paper) == json.dumps(settings.defaults())
    a, b = settings.defaults(), settings.defaults()
    a["training"]["lr"] = 1.0
    a["seeds"].append(9)
    assert b["training"]["lr"] == 0.001 and b["seeds"] == [0, 1, 2]  # fresh copies


def test_readme_is_generated_from_the_models() -> None:
    assert README.read_text() == settings.readme(), \
        "stale: python -m benchmark.config_schema --readme > benchmark/profiles/README.md"
    assert settings.main(["--check", str(README)]) == 0


def _leaves(model, prefix=""):
    for name, info in model.model_fields.items():
        sub = settings._section(info.annotation)
        if sub is not None:
            yield from _leaves(sub, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", info


def test_every_key_is_in_the_readme_with_a_description() -> None:
    text = README.read_text()
    keys = list(_leaves(settings.Settings))
    assert len(keys) > 90
    for key, info in keys:
        assert info.description, key
        assert f"| `{key}` |" in text, key


def _with(key: str, value):
    cfg = settings.defaults()
    cur = cfg
    parts = key.split(".")
    for p in parts[:-1]:
        cur = cur[p]
    cur[parts[-1]] = value
    return cfg


@pytest.mark.parametrize("key,value,expected", [
    ("training.max_epochs", "3", "an integer >= 1"),
    ("training.max_epochs", 3.0, "an integer >= 1"),
    ("training.max_epochs", True, "an integer >= 1"),
    ("training.epoch_windows", 0, "an integer >= 1 or null"),
    ("training.lr", 0, "a number > 0.0"),
    ("training.lr", float("nan"), "a number > 0.0"),
    ("training.progress", 1, "true or false"),
    ("training.device", "tpu", "one of cpu, cuda, auto"),
    ("window", 25, "an integer in 4..24"),
    ("seeds", [], "a non-empty JSON list, each an integer >= 0"),
    ("seeds", [0, -1], "a non-empty JSON list, each an integer >= 0"),
    ("tasks", ["forecast", "nope"], "a non-empty JSON list of forecast, forecast_planned, inverse_dynamics"),
    ("accel_filter.forecast", "acausal", "one of causal, zero_phase"),
    ("detection.contacts.levels", [0.1, 0], "each a number > 0.0"),
    ("detection.observer.method", "svd", "one of ols, wls, lmi"),
    ("detection.roc_factors", [0.1, 10.0, 2.5], "a JSON list [lo, hi, n]"),
    ("excitation.criterion", "trace", "one of cond, logdet"),
    ("ur10e.folds", 19, "an integer in 2..18"),
    ("twin.overrides", [], "an object"),
])
def test_bad_values_name_the_key_and_what_is_expected(key, value, expected) -> None:
    with pytest.raises(ConfigError) as err:
        settings.check(_with(key, value))
    assert str(err.value).startswith(f"config key {key!r} = {value!r}: expected ")
    assert expected in str(err.value)


@pytest.mark.parametrize("key,value", [("training.epoch_windows", None), ("training.lr", 3), ("window", 4),
                                       ("noise_sweep.scales", [0, 2.5]), ("seeds", [7]),
                                       ("traces.predictors", []), ("detection.observer.friction", "stribeck")])
def test_good_values_pass(key, value) -> None:
    settings.check(_with(key, value))


def test_choices_are_the_vocabularies_of_their_modules() -> None:
    """One place per vocabulary: a value is accepted exactly when the owning module lists it."""
    from benchmark.executors import EXECUTORS
    from learners.training import LR_SCHEDULES

    for v in LR_SCHEDULES:
        settings.check(_with("training.lr_schedule", v))
    for v in EXECUTORS:
        settings.check(_with("executor", v))
    with pytest.raises(ConfigError, match="one of " + ", ".join(LR_SCHEDULES)):
        settings.check(_with("training.lr_schedule", "cosine"))
    # the executor's name is checked by config.validate (the schema imports nothing of the executors)
    with pytest.raises(ConfigError, match="config key 'executor' = 'cluster': expected one of " + ", ".join(EXECUTORS)):
        config.load("quick", None, ["executor=cluster"])


def test_unknown_keys_are_refused_by_the_models_too() -> None:
    cfg = settings.defaults()
    cfg["training"]["lr_shedule"] = "plateau"
    with pytest.raises(ConfigError, match=r"unknown config key 'training.lr_shedule'; valid keys here: .*lr_schedule"):
        settings.check(cfg)
    with pytest.raises(ConfigError, match=r"unknown config key 'training.lr_shedule' in --set"):
        config.load("quick", None, ["training.lr_shedule=none"])


def test_load_keeps_the_values_as_written() -> None:
    """An integer given for a number stays an integer (the unit key hashes the dict): no coercion by the models."""
    cfg = config.load("quick", None, ["training.lr=1", "noise_sweep.scales=[1, 2.5]"])
    assert type(cfg["training"]["lr"]) is int and [type(x) for x in cfg["noise_sweep"]["scales"]] == [int, float]
    before = copy.deepcopy(cfg)
    config.validate(cfg)
    assert json.dumps(cfg) == json.dumps(before)


@pytest.mark.parametrize("override,needle", [
    ("twin.overrides.rate_hertz=12", "unknown config key 'twin.overrides.rate_hertz'; valid keys here: "),
    ("twin.overrides.seed=3", "unknown config key 'twin.overrides.seed'"),  # that is twin.seed
    ('twin.overrides.rate_hz="fast"', "config key 'twin.overrides.rate_hz' = 'fast': expected a number"),
    ("twin.overrides.n_train=4.5", "config key 'twin.overrides.n_train' = 4.5: expected an integer"),
    ("twin.overrides.test_samples=[1,2,3]", "expected a JSON list of 2, each an integer"),
    ("twin.overrides.keep_components=1", "expected true or false"),
])
def test_twin_overrides_are_checked_against_the_twin_config_fields(override, needle) -> None:
    with pytest.raises(ConfigError) as err:
        config.load("quick", None, [override])
    assert needle in str(err.value)


def test_twin_overrides_model_follows_the_dataclass() -> None:
    from dataclasses import fields

    from benchmark.data.twin import TwinConfig

    model = settings.twin_overrides_model()
    assert set(model.model_fields) == {f.name for f in fields(TwinConfig)} - set(settings.TWIN_OWN)
    cfg = config.load("quick", None, ["twin.overrides.rate_hz=12", "twin.overrides.fc=[1, 2, 3, 4, 5, 6.5]"])
    assert cfg["twin"]["overrides"]["rate_hz"] == 12 and cfg["twin"]["overrides"]["fc"] == [1, 2, 3, 4, 5, 6.5]
    t = settings.view(cfg, "twin")
    assert t.overrides.rate_hz == 12 and type(t.overrides.rate_hz) is int  # as written: the twin key hashes it
    assert t.overrides.fc == (1, 2, 3, 4, 5, 6.5) and t.overrides.test_samples == (400, 500)


def test_twin_overrides_model_is_built_from_the_field_types() -> None:
    """Each ``twin.overrides`` key takes its ``TwinConfig`` field's type (from the dataclass, not its source text),
    the default of every field passes as JSON, the description is the field's ``doc``, and a field type with no
    JSON form is refused when the model is built (not left unchecked)."""
    from dataclasses import fields

    from benchmark.data.twin import TwinConfig

    model = settings.twin_overrides_model()
    defaults = {f.name: f.default for f in fields(TwinConfig) if f.name in model.model_fields}
    as_json = json.loads(json.dumps(defaults))
    assert model.model_validate(as_json).model_dump() == defaults  # tuples back as tuples
    for f in fields(TwinConfig):
        if f.name in model.model_fields:
            assert model.model_fields[f.name].description == f.metadata["doc"] != ""
    with pytest.raises(TypeError, match="TwinConfig.x: type"):
        settings._twin_type(dict[str, int], "x")
    with pytest.raises(ConfigError, match=r"accel_frac' = \[0.5, 1.0, 2.0\]: expected a JSON list of 2"):
        config.load("quick", None, ["twin.overrides.accel_frac=[0.5, 1.0, 2.0]"])


def test_view_is_typed_and_frozen_and_the_run_keeps_the_dict() -> None:
    import pydantic

    cfg = config.load("quick", None, ["training.lr=1"])
    before = json.dumps(cfg)
    v = settings.view(cfg)
    assert v.training.max_epochs == 6 and v.split_options.val_by == "clip" and v.twin.overrides.n_train == 48
    assert v.twin.overrides.model_fields_set == set(cfg["twin"]["overrides"])
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        v.training.max_epochs = 9
    assert settings.view(cfg, "noise_sweep").scales == [1.0, 6.0]
    assert json.dumps(cfg) == before and type(cfg["training"]["lr"]) is int
    cfg["twin"]["overrides"]["rate_hz"] = "x"
    with pytest.raises(ConfigError, match="config key 'twin.overrides.rate_hz' = 'x': expected a number"):
        settings.view(cfg, "twin")


def test_training_defaults_are_the_library_s_but_where_the_table_says_why() -> None:
    """One place per training default: a ``training`` key that is a :class:`learners.training.Training` field has
    the library's default, unless :data:`TRAINING_DEFAULTS_DIFFER` gives the benchmark's own (it must differ, and
    the README row names both); the unit key's training keys are derived from the same fields."""
    from dataclasses import fields

    from benchmark.stages.units import OUTSIDE_KEY, TRAINING_KEYS
    from learners.training import Training

    library = {f.name: f.default for f in fields(Training)}
    section = settings.Training.model_fields
    assert settings.LIBRARY_TRAINING_KEYS == tuple(k for k in section if k in library)
    assert set(settings.TRAINING_DEFAULTS_DIFFER) <= set(settings.LIBRARY_TRAINING_KEYS)
    text = README.read_text()
    for key in settings.LIBRARY_TRAINING_KEYS:
        if key in settings.TRAINING_DEFAULTS_DIFFER:
            value, why = settings.TRAINING_DEFAULTS_DIFFER[key]
            assert section[key].default == value != library[key] and why
            assert f"the library's `Training` has {json.dumps(library[key])}: {why}" in text
        else:
            assert section[key].default == library[key] and type(section[key].default) is type(library[key]), key
    assert TRAINING_KEYS == tuple(k for k in settings.LIBRARY_TRAINING_KEYS if k not in OUTSIDE_KEY)
    assert "progress" not in TRAINING_KEYS and "max_val_windows" not in TRAINING_KEYS


def test_one_predictor_option_check_for_the_config_and_the_units() -> None:
    from benchmark.stages.units import predictor_options

    cfg = config.load("quick")
    cfg["predictor_options"] = {"cnn_tcn": {"chanels": 8}}
    with pytest.raises(ConfigError) as a:
        config.validate(cfg)
    with pytest.raises(ConfigError) as b:
        predictor_options(cfg, "cnn_tcn")
    assert str(a.value) == str(b.value) and "unknown option(s) ['chanels']" in str(a.value)
    cfg["predictor_options"] = {"cnn_tcn": {"seed": 3}}  # set by each unit, never an option
    with pytest.raises(ConfigError, match="unknown option"):
        predictor_options(cfg, "cnn_tcn")
