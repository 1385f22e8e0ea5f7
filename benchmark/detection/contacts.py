"""Contact injection with exact truth: known external joint torques added to the measured torque of clips.

Model of a contact. The twin's arm tracks its motion exactly (a stiff position controller, see
:mod:`benchmark.data.twin`), so an external contact torque does not change the kinematics: the drives take it up, and
the measured joint torque becomes ``tau_measured = tau + tau_ext`` (``tau`` the contact-free measured torque,
``tau_ext`` the injected one; the sign convention of every residual in :mod:`benchmark.detection` is
``r = tau_measured - model``, so a detector sees ``+tau_ext``). The external torque is added to the clip's torque
**before** any windowing, so a forecast window, whose input holds the measured torque up to ``t``, sees the contact
torque of the past samples exactly as a real forecast predictor would (the trap of forecast-based detection). The
motor current is updated consistently (``current + tau_ext / drive_gain``) when the drive gain is given, else dropped;
the twin's noise-free torque ``extra["tau_true"]`` stays the contact-free one; ``extra["tau_ext"]`` holds the truth.

Each contact acts on **one joint** (the smallest torque a detector sees on that joint is then a per-joint number):

* ``impulse``: a rectangular pulse of ``impulse_s`` (at least one sample; 0.08 s = 2 samples at 24 Hz) at full
  magnitude, as a short collision;
* ``sustained``: a push of ``U(sustained_s)`` seconds, ramped linearly up over ``ramp_s`` (sample ``i`` of the ramp at
  ``(i + 1) / n_ramp`` of the magnitude), held, and ramped down over the last ``n_ramp`` samples, as a hand push.

Magnitudes: ``levels`` x the joint's largest ``|tau|`` over the evaluated samples of the contact-free clips (the
scale the tables' Err % also uses), a random sign. The contacts cycle through every combination joint x kind x level,
each cycle in its own seeded random order; the onset phase alternates between *moving* and *resting* (the first sample
of the wanted phase within ``search_s`` after the gap; where there is none, the contact starts anyway and its phase is
what it found). Placement walks through the clips: a gap ``U(gap_s)``, the contact, a guard of ``guard`` samples after
its end (where residuals may still carry it), then the next gap. Contacts start no earlier than ``first`` (the first
evaluated sample plus the shortest gap) and end ``guard`` samples before the clip ends. At least ``repeats`` cycles
are placed: when the clips are too short for them, further *replicas* (copies of the clips with their own placement)
are used, up to ``max_replicas`` (contacts that still do not fit are counted in :attr:`Injection.n_dropped`); with
``fill`` (default) placement goes on to the end of the last replica's clips, so every clip is used and long test sets
get many cycles. Everything is deterministic by ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from benchmark.data.motion import moving_mask
from benchmark.data.schema import Clip

KINDS = ("impulse", "sustained")
PHASES = ("moving", "resting")


@dataclass(frozen=True)
class ContactSpec:
    """What to inject (units in the comments); defaults are the benchmark's (``detection.contacts`` config)."""

    seed: int = 0
    kinds: tuple[str, ...] = KINDS
    levels: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)  # fraction of the joint's max |tau| (contact-free clips)
    impulse_s: float = 0.08  # s, rectangular pulse (>= 1 sample)
    sustained_s: tuple[float, float] = (1.0, 3.0)  # s, uniform range of a push's duration
    ramp_s: float = 0.2  # s, linear ramp up and down of a push (>= 1 sample)
    gap_s: tuple[float, float] = (2.0, 5.0)  # s, uniform range of the contact-free gap before a contact
    search_s: float = 5.0  # s, how far after the gap the wanted onset phase is looked for
    repeats: int = 1  # occurrences (at least) of every joint x kind x level combination
    fill: bool = True  # go on placing contacts (further cycles of the combinations) to the end of the clips
    max_replicas: int = 8  # copies of the clips at most

    def __post_init__(self) -> None:
        bad = sorted(set(self.kinds) - set(KINDS))
        if bad or not self.kinds:
            raise ValueError(f"contact kinds must be a non-empty subset of {KINDS}, got {self.kinds}")
        if not self.levels or any(not (lv > 0) for lv in self.levels):
            raise ValueError(f"contact levels must be > 0 (fractions of max |tau|), got {self.levels}")
        if not (self.sustained_s[0] > 0 and self.sustained_s[1] >= self.sustained_s[0]):
            raise ValueError(f"sustained_s must be (lo, hi) with 0 < lo <= hi [s], got {self.sustained_s}")
        if not (self.gap_s[0] > 0 and self.gap_s[1] >= self.gap_s[0]):
            raise ValueError(f"gap_s must be (lo, hi) with 0 < lo <= hi [s], got {self.gap_s}")
        if self.repeats < 1 or self.max_replicas < 1:
            raise ValueError("repeats and max_replicas must be >= 1")

    @classmethod
    def from_config(cls, d: dict) -> ContactSpec:
        """From the ``detection.contacts`` config section (lists become tuples)."""
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**kw)


@dataclass(frozen=True)
class Contact:
    """One injected contact: on joint ``joint`` (0-based) of clip ``clip`` (index into the injected clips), nonzero
    on samples ``start .. end - 1``; ``torque_nm`` the signed peak torque [Nm]; ``phase`` at onset."""

    clip: int
    start: int
    end: int
    joint: int
    torque_nm: float
    kind: str
    phase: str
    level: float  # the fraction of the joint's max |tau| it was drawn at
    ramp: int = 1  # samples of the linear ramp (sustained) or 1 (impulse)

    @property
    def magnitude_nm(self) -> float:
        return abs(self.torque_nm)

    def profile(self) -> np.ndarray:
        """The contact torque on its joint over samples ``start .. end - 1`` [Nm]."""
        n = self.end - self.start
        i = np.arange(n)
        shape = np.ones(n)
        if self.kind == "sustained" and self.ramp > 1:
            shape = np.minimum(1.0, np.minimum(i + 1, n - i) / self.ramp)
        return self.torque_nm * shape

    def to_dict(self) -> dict:
        return {"clip": self.clip, "start": self.start, "end": self.end, "joint": self.joint,
                "torque_nm": self.torque_nm, "kind": self.kind, "phase": self.phase, "level": self.level,
                "ramp": self.ramp}


@dataclass
class Injection:
    """Injected clips (replica-major: replica 0's clips, then replica 1's, ...) and the contacts' truth."""

    clips: list[Clip]
    contacts: list[Contact]
    scale_nm: np.ndarray  # (n,) max |tau| per joint the levels refer to [Nm]
    n_replicas: int
    n_planned: int
    source: list[int] = field(default_factory=list)  # index of the contact-free clip each injected clip copies

    @property
    def n_dropped(self) -> int:
        return max(0, self.n_planned - len(self.contacts))


def contact_torque(contacts: list[Contact], clip: int, n_samples: int, n_joints: int) -> np.ndarray:
    """``tau_ext`` (T, n) [Nm] of clip ``clip`` from the contacts' truth (what :func:`inject` adds)."""
    out = np.zeros((n_samples, n_joints))
    for c in contacts:
        if c.clip == clip:
            out[c.start:c.end, c.joint] += c.profile()
    return out


def joint_scale(clips: list[Clip], first: int) -> np.ndarray:
    """Largest ``|tau|`` per joint over samples ``first..`` of the clips [Nm] (the scale of the contact levels)."""
    return np.max(np.abs(np.concatenate([np.asarray(c.tau, float)[first:] for c in clips])), axis=0)


def inject(clips: list[Clip], spec: ContactSpec, rate_hz: float, first: int, guard: int,
           gain: np.ndarray | None = None, scale_nm: np.ndarray | None = None) -> Injection:
    """Plan contacts (module docstring) and add them to copies of ``clips``.

    ``rate_hz`` [Hz] converts the spec's seconds to samples; ``first``: the first evaluated sample of every clip;
    ``guard`` [samples]: contact-free samples kept after every contact (and before a clip's end); ``gain`` [Nm/A]:
    drive gains to keep the current consistent; ``scale_nm``: the per-joint scale of the levels (default
    :func:`joint_scale`).
    """
    if not clips:
        raise ValueError("no clips to inject contacts into")
    n = clips[0].n_joints
    scale = joint_scale(clips, first) if scale_nm is None else np.asarray(scale_nm, float)
    combos = [(j, kind, lv) for j in range(n) for kind in spec.kinds for lv in spec.levels]
    minimum = len(combos) * spec.repeats

    def combo(i: int) -> tuple[int, str, float]:
        """The i-th contact to place: cycle ``i // len(combos)`` is its own seeded permutation of the combos."""
        cyc, pos = divmod(i, len(combos))
        return combos[int(np.random.default_rng([spec.seed, 99, cyc]).permutation(len(combos))[pos])]

    n_imp = max(1, int(round(spec.impulse_s * rate_hz)))
    n_ramp = max(1, int(round(spec.ramp_s * rate_hz)))
    search = max(1, int(round(spec.search_s * rate_hz)))
    moving = [moving_mask(np.asarray(c.qd, float)) for c in clips]
    contacts: list[Contact] = []
    out_clips: list[Clip] = []
    source: list[int] = []
    k = 0  # contacts placed so far (= index of the next one)
    replica = 0
    while replica < spec.max_replicas:
        for ci, clip in enumerate(clips):
            rng = np.random.default_rng([spec.seed, replica, ci])
            T = len(clip)
            idx = len(out_clips)
            cursor = first
            mine: list[Contact] = []
            while spec.fill or k < minimum:
                j, kind, lv = combo(k)
                want = PHASES[k % 2]
                cursor += int(round(rng.uniform(*spec.gap_s) * rate_hz))
                if kind == "impulse":
                    length, ramp = n_imp, 1
                else:
                    length = max(2 * n_ramp + 1, int(round(rng.uniform(*spec.sustained_s) * rate_hz)))
                    ramp = n_ramp
                sign = 1.0 if rng.uniform() < 0.5 else -1.0
                last_start = T - guard - length
                if cursor > last_start:
                    break
                hits = np.flatnonzero(moving[ci][cursor:min(cursor + search, last_start + 1)] == (want == "moving"))
                start = cursor + int(hits[0]) if hits.size else cursor
                phase = "moving" if moving[ci][start] else "resting"
                c = Contact(clip=idx, start=int(start), end=int(start + length), joint=int(j),
                            torque_nm=float(sign * lv * scale[j]), kind=kind, phase=phase, level=float(lv),
                            ramp=int(ramp))
                mine.append(c)
                k += 1
                cursor = c.end + guard
            tau_ext = contact_torque(mine, idx, T, n)
            contacts += mine
            tau = np.asarray(clip.tau, float) + tau_ext
            current = None
            if clip.current is not None and gain is not None:
                current = np.asarray(clip.current, float) + tau_ext / np.asarray(gain, float)
            meta = replace(clip.meta, name=f"{clip.meta.name}#contacts{replica}",
                           extra={**clip.meta.extra, "contacts_replica": replica, "contacts_of": clip.meta.name})
            out_clips.append(Clip(t=clip.t, q=clip.q, qd=clip.qd, meta=meta, current=current, tau=tau,
                                  extra={**clip.extra, "tau_ext": tau_ext}))
            source.append(ci)
            if k >= minimum and not spec.fill:
                break
        replica += 1
        if k >= minimum:
            break
    return Injection(clips=out_clips, contacts=contacts, scale_nm=scale, n_replicas=replica, n_planned=minimum,
                     source=source)
