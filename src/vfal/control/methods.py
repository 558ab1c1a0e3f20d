"""The paper's methods as named configurations, each defined here and nowhere else.

All share the approaching stage (vision: target filter + cross-coupled PD tracker) and differ
in the contact stage. Paper references: Experiment (i)-(v) and the Ablation Studies.

===============================  =============================================================
name                             what it is
===============================  =============================================================
``vision``                       (i) Vision: vision-only insertion at the estimated base pose.
                                 In contact the tracker keeps following the hole and goes
                                 deeper at the insertion speed; force only ends the insertion
                                 (F_max) - it takes no part in the decision.
``admittance``                   (ii) Admittance: force only, G fixed at the prior G0,
                                 lambda = 0. Terminal velocity: the base velocity predicted at
                                 contact, held (notes: force-only methods).
``online_learning``              (iii) Online Learning: (ii) with G learned online (LML).
``sync_vfal``                    (iv) Synchronous VFAL: VFAL with vision and force
                                 synchronised by blocking on each pose estimate: one decision
                                 per new estimate (20 Hz) on the wrench of that cycle, the
                                 decision executed until the next (its pose carried along by
                                 its terminal velocity, its velocity term's gain scaled to the
                                 50 ms decision period). The estimate goes through the same
                                 Kalman filter, folded in at its capture time: the paper's
                                 table drops a "Sync without Kalman" row (0 %), so its
                                 Synchronous VFAL had the filter. The approach stage is the
                                 shared one.
``vfal``                         (v) VFAL: asynchronous, a decision every 8 ms cycle, vision
                                 folded in at its capture time, lambda = 0.1, LML on.
``vfal_no_online_learning``      Ablation: VFAL with G fixed at G0.
``high_frequency_controller``    Ablation: setpoints at 125 Hz but force sensed at the vision
                                 rate, synchronised as in sync_vfal (the wrench and the
                                 learning pair refresh only with a new estimate; a decision
                                 every cycle on the held wrench and the filter's prediction).
``vfal_adaptive``                Beyond the paper: VFAL with lambda adapted to the target
                                 filter's confidence (:func:`.vision_regularised.adaptive_lambda`).
``vfal_no_jam_recovery``         Fair ablation: VFAL without the fin-peak jam recovery.
``admittance_jam_recovery``      Fair ablation: (ii) with VFAL's jam recovery.
``online_learning_jam_recovery`` Fair ablation: (iii) with VFAL's jam recovery.
``online_learning_no_axial_floor`` Fair ablation: (iii) without the axial stiffness floor.
``vfal_no_axial_floor``          Fair ablation: VFAL without the axial stiffness floor (the
                                 paper's literal solve).
``vfal_plus``                    Beyond the paper, this project's method (docs/control.md,
                                 "VFAL+"): VFAL that stays in force control through a vision
                                 loss in contact, relieves lateral contact force beyond a
                                 deadband (:mod:`.lateral_relief`), smooths its terminal
                                 velocity over 0.05 s instead of 0.1 s, lets its target
                                 filter follow manoeuvres (acceleration PSD 3e-2 m^2/s^3),
                                 inserts at 7.5 mm/s instead of 5, and backs off to a light
                                 touch when the tip presses on the panel beside the bore
                                 (the surface search), and, once a fin is through, follows
                                 the held nut's lateral motion measured through the
                                 gripper's spring (:mod:`.contact_tracker`).
``vfal_plus_retreat``            Ablation of vfal_plus: retreats on a vision loss in contact.
``vfal_plus_no_relief``          Ablation of vfal_plus: without the lateral relief.
``vfal_plus_slow_twist``         Ablation of vfal_plus: VFAL's 0.1 s terminal-velocity
                                 smoothing.
``vfal_plus_steady_filter``      Ablation of vfal_plus: VFAL's target filter (PSD 6e-3).
``vfal_plus_slow_insert``        Ablation of vfal_plus: VFAL's 5 mm/s insertion speed.
``vfal_plus_no_search``          Ablation of vfal_plus: without the surface search.
``vfal_plus_no_tracking``        Ablation of vfal_plus: without the contact tracker.
===============================  =============================================================

A variant of a named method is written ``NAME[field=value,...]``: the method with fields of its
:class:`~vfal.control.config.ControllerConfig` set, by their dotted paths, to YAML scalars, e.g.
``vfal_plus[tracker.standoff_m=0.01,contact_tracking.measurement_std_mm=0.5]``. It is a method
name like any other (``vfal run --method``, ``vfal bench sweep --method``; results lines carry
it whole), so that a tuning run can be repeated from its own record (:func:`parse_method`).

The lambda ablation (1, 0.1, 0.01) is ``method_config("vfal", lambda_reg=...)``; lambda is a
parameter of every vision-regularised method. The recoveries (paper, end of Method) are part
of VFAL: the fin-peak jam recovery is on for the VFAL family and off for the baselines (i)-(iii),
whose failed attempts run on to F_max and are judged by the fins left outside, as in the paper's
tables. Every method retreats when tracking is lost during the shared approach; in contact only
those that use vision do.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from vfal.config import ConfigError, validate_model
from vfal.control.config import (
    ContactPolicy,
    ControllerConfig,
    MethodConfig,
    TargetFilterConfig,
    TerminalVelocity,
)

_FORCE_ONLY = {
    "contact_policy": ContactPolicy.FORCE,
    "terminal_velocity": TerminalVelocity.PRE_CONTACT,
    "jam_recovery": False,
    "retreat_on_lost_in_contact": False,
}


@dataclass(frozen=True)
class MethodSpec:
    """A named method.

    Attributes:
        method: The method's knobs.
        lambda_reg: lambda of eq. 2 [N^2/mm^2]; None: the configuration's (0.1), and the
            method takes a lambda override (the lambda ablation).
        compensate_latency: The target filter folds estimates in at their capture time.
        updates: Further :class:`ControllerConfig` values of this method, by field (a
            section's fields as a dict), over the shared ones.
    """

    method: MethodConfig
    lambda_reg: float | None = None
    compensate_latency: bool = True
    updates: Mapping[str, Any] = field(default_factory=dict)


def _spec(name: str, lambda_reg: float | None = None, **knobs: Any) -> MethodSpec:
    return MethodSpec(MethodConfig(name=name, **knobs), lambda_reg)


_FORCE_ONLY_RECOVERING = {**_FORCE_ONLY, "jam_recovery": True}
# The paper's literal solve: the learned axial stiffness as it is, no floor.
_NO_FLOOR: dict[str, Any] = {"insertion": {"axial_stiffness_floor_n_per_mm": None}}

# vfal_plus (docs/control.md, "VFAL+"): each ingredient, and the ablation that removes it.
_PLUS_KNOBS: dict[str, Any] = {
    "retreat_on_lost_in_contact": False,
    "lateral_relief": True,
    "surface_search": True,
    "contact_tracking": True,
}
_PLUS_UPDATES: dict[str, Any] = {
    "terminal_velocity_smoothing_s": 0.05,
    "target_filter": {"accel_psd_m2_s3": 3e-2},
    "insertion": {"insert_speed_m_s": 0.0075},
}


def _plus(name: str, knobs: Mapping[str, Any] = {}, drop: tuple[str, ...] = ()) -> MethodSpec:
    updates = {k: v for k, v in _PLUS_UPDATES.items() if k not in drop}
    return MethodSpec(MethodConfig(name=name, **{**_PLUS_KNOBS, **knobs}), None, True, updates)


METHODS: dict[str, MethodSpec] = {
    "vision": _spec(
        "vision", 0.0, contact_policy=ContactPolicy.VISION, learn_online=False, jam_recovery=False
    ),
    "admittance": _spec("admittance", 0.0, learn_online=False, **_FORCE_ONLY),
    "online_learning": _spec("online_learning", 0.0, learn_online=True, **_FORCE_ONLY),
    "sync_vfal": _spec("sync_vfal", decide_on_vision=True),
    "vfal": _spec("vfal"),
    "vfal_no_online_learning": _spec("vfal_no_online_learning", learn_online=False),
    "high_frequency_controller": _spec("high_frequency_controller", force_at_vision_rate=True),
    "vfal_adaptive": _spec("vfal_adaptive", adaptive_lambda=True),
    # Fair ablations (docs/control.md, section 6): the recovery and the axial floor moved
    # between the paper's methods, each a single change of a named method.
    "vfal_no_jam_recovery": _spec("vfal_no_jam_recovery", jam_recovery=False),
    "admittance_jam_recovery": _spec(
        "admittance_jam_recovery", 0.0, learn_online=False, **_FORCE_ONLY_RECOVERING
    ),
    "online_learning_jam_recovery": _spec(
        "online_learning_jam_recovery", 0.0, learn_online=True, **_FORCE_ONLY_RECOVERING
    ),
    "online_learning_no_axial_floor": MethodSpec(
        MethodConfig(name="online_learning_no_axial_floor", learn_online=True, **_FORCE_ONLY),
        0.0,
        True,
        _NO_FLOOR,
    ),
    "vfal_no_axial_floor": MethodSpec(
        MethodConfig(name="vfal_no_axial_floor"), None, True, _NO_FLOOR
    ),
    "vfal_plus": _plus("vfal_plus"),
    "vfal_plus_retreat": _plus("vfal_plus_retreat", {"retreat_on_lost_in_contact": True}),
    "vfal_plus_no_relief": _plus("vfal_plus_no_relief", {"lateral_relief": False}),
    "vfal_plus_slow_twist": _plus("vfal_plus_slow_twist", drop=("terminal_velocity_smoothing_s",)),
    "vfal_plus_steady_filter": _plus("vfal_plus_steady_filter", drop=("target_filter",)),
    "vfal_plus_slow_insert": _plus("vfal_plus_slow_insert", drop=("insertion",)),
    "vfal_plus_no_search": _plus("vfal_plus_no_search", {"surface_search": False}),
    "vfal_plus_no_tracking": _plus("vfal_plus_no_tracking", {"contact_tracking": False}),
}


def method_names() -> list[str]:
    return list(METHODS)


_VARIANT = re.compile(r"([A-Za-z0-9_]+)\[(.*)\]", re.DOTALL)


def parse_method(name: str) -> tuple[str, dict[str, Any]]:
    """A method name as ``(named method, ControllerConfig updates)``: ``NAME`` gives no updates,
    ``NAME[a.b=1,c=true]`` the nested updates ``{"a": {"b": 1}, "c": True}`` (values are YAML
    scalars). Whether the fields exist and the values are allowed is checked by
    :func:`method_config`.

    Raises:
        KeyError: the named method is unknown. ConfigError: a variant that does not parse.
    """
    m = _VARIANT.fullmatch(name)
    base, body = (m.group(1), m.group(2)) if m else (name, None)
    if base not in METHODS:
        raise KeyError(
            f"unknown method '{base}': allowed values {list(METHODS)}, each also as a variant "
            "NAME[field=value,...]"
        )
    updates: dict[str, Any] = {}
    if body is None:
        return base, updates
    for item in body.split(","):
        path, eq, text = item.partition("=")
        keys = path.strip().split(".")
        if not eq or not all(keys):
            raise ConfigError(f"method {name!r}: expected FIELD=VALUE, got {item.strip()!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError(
                f"method {name!r}: {path.strip()} = {text.strip()!r}: not a YAML scalar"
            ) from None
        if isinstance(value, dict | list):
            raise ConfigError(f"method {name!r}: {path.strip()} = {text.strip()!r}: not a scalar")
        node = updates
        for k in keys[:-1]:
            child = node.setdefault(k, {})
            if not isinstance(child, dict):
                raise ConfigError(f"method {name!r}: {path.strip()} set twice")
            node = child
        if keys[-1] in node:
            raise ConfigError(f"method {name!r}: {path.strip()} set twice")
        node[keys[-1]] = value
    return base, updates


def method_problem(name: str) -> str | None:
    """What is wrong with a method name (unknown, or a variant that does not parse or
    validate), in one message; None for a usable name."""
    try:
        method_config(name)
    except KeyError as err:
        return str(err.args[0])
    except ValueError as err:  # a variant's ConfigError, or a method's own check
        return str(err)
    return None


def method_config(
    name: str,
    base: ControllerConfig | None = None,
    *,
    lambda_reg: float | None = None,
    **overrides: Any,
) -> ControllerConfig:
    """The :class:`ControllerConfig` of a named method.

    Args:
        name: One of :func:`method_names`, or a variant of one (``NAME[field=value,...]``).
        base: Shared settings (world numbers, gains); default :class:`ControllerConfig()`.
        lambda_reg: Overrides lambda of a vision-regularised method (the lambda ablation).
        **overrides: Further fields of :class:`MethodConfig` (e.g. ``jam_recovery=True``).

    Raises:
        KeyError: unknown name. ValueError: lambda for a method that has none (force-only or
            vision-only), or an invalid override; a ConfigError (a ValueError) for a variant
            (``NAME[field=value,...]``, :func:`parse_method`) that does not parse or validate.
    """
    full_name = name
    name, variant = parse_method(name)
    spec = METHODS[name]
    method, compensate = spec.method, spec.compensate_latency
    cfg = base if base is not None else ControllerConfig()
    if spec.updates:
        cfg = ControllerConfig.model_validate(_merged(cfg.model_dump(), spec.updates))
    if lambda_reg is not None and spec.lambda_reg is not None:
        raise ValueError(
            f"method {name!r} has no pose regulariser; lambda is fixed at {spec.lambda_reg}"
        )
    if lambda_reg is None:
        lambda_reg = spec.lambda_reg if spec.lambda_reg is not None else cfg.insertion.lambda_reg
    insertion = cfg.insertion.model_copy(update={"lambda_reg": lambda_reg})
    tf: TargetFilterConfig = cfg.target_filter.model_copy(update={"compensate_latency": compensate})
    if overrides:
        method = MethodConfig.model_validate({**method.model_dump(), **overrides})
    data = {
        **cfg.model_dump(),
        "method": method.model_dump(),
        "insertion": insertion.model_dump(),
        "target_filter": tf.model_dump(),
    }
    if variant:
        # A variant's fields last, over everything the method sets: a ConfigError naming the
        # field, the value and what is allowed.
        return validate_model(
            ControllerConfig, _merged(data, variant), f"method {full_name!r}", kind="variant"
        )
    # Re-validate the whole (model_copy does not validate its updates).
    return ControllerConfig.model_validate(data)


def _merged(data: dict[str, Any], updates: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with ``updates`` applied field by field, sections (dicts) merged recursively."""
    out = dict(data)
    for key, value in updates.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out
