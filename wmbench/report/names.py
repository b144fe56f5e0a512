"""Display names: the paper's spelling of observers, conditions and scores, in one place.

Figures, LaTeX tables and ``wmbench plot`` show ``GRU-EKF†`` where the CLI and the
store say ``gru_ekf+lb``. A model name is ``BASE[-ABLATION][+CURRICULUM][@SEED][~SCENARIO]``
(wmbench.learned.zoo); each part maps through the tables below, and a name (or part)
that is not listed is shown as it is, so a user's own observer keeps its name.

Text comes in two flavours: ``math=True`` (matplotlib mathtext, ``$\\sigma_r$``) for
figures, plain Unicode (``σ_r``) otherwise.
"""

from __future__ import annotations

import re

BASES = {"dr": "DR", "ekf": "EKF", "gru_dr": "GRU-DR", "ssm_dr": "SSM-DR",
         "gru_ekf": "GRU-EKF", "ssm_ekf": "SSM-EKF", "analytic": "analytic"}
ABLATIONS = {"nosel": "no selectivity", "nomask": "no mask"}
# curriculum suffix -> (mark after the model, words in brackets): the paper's dagger for +lb
CURRICULA = {"lb": ("†", ""), "std300": ("", "standard-300"),
             "dm300": ("", "deployment-matched-300")}

_NAME = re.compile(r"^(?P<base>[A-Za-z0-9_]+?)(?:-(?P<abl>[A-Za-z0-9_]+))?"
                   r"(?:\+(?P<cur>[A-Za-z0-9_\-]+))?(?:@(?P<seed>\d+))?"
                   r"(?:~(?P<scn>[A-Za-z0-9_.\-]+))?$")


def parts(observer: str) -> dict[str, str] | None:
    """base, ablation, curriculum, seed, scenario of a model name (None: not one)."""
    m = _NAME.match(observer)
    if m is None:
        return None
    return {"base": m["base"], "ablation": m["abl"] or "", "curriculum": m["cur"] or "",
            "seed": m["seed"] or "", "scenario": m["scn"] or ""}


def observer(name: str) -> str:
    """``gru_ekf+lb@1`` -> ``GRU-EKF† (seed 1)``; unknown names unchanged."""
    p = parts(name)
    if p is None or p["base"] not in BASES:
        return name
    out = BASES[p["base"]]
    extra = []
    if p["ablation"]:
        extra.append(ABLATIONS.get(p["ablation"], p["ablation"]))
    if p["curriculum"]:
        mark, words = CURRICULA.get(p["curriculum"], ("", p["curriculum"]))
        out += mark
        extra += [words] if words else []
    if p["seed"]:
        extra.append(f"seed {p['seed']}")
    if extra:
        out += " (" + ", ".join(extra) + ")"
    if p["scenario"]:
        out += f" [trained in {p['scenario']}]"
    return out


# condition axis -> (plain label, mathtext label, unit, one condition's plain and mathtext
# label with {v} for its value)
AXES = {"dropout_len": ("outage length", "outage length", "steps of 0.1 s",
                        "outage {v} steps", "outage {v} steps"),
        "sig_r": ("range noise σ_r", r"range noise $\sigma_r$", "m",
                  "σ_r = {v} m", r"$\sigma_r$ = {v} m"),
        "n_landmarks": ("active landmarks", "active landmarks", "",
                        "{v} landmarks", "{v} landmarks"),
        "gyro_bias": ("gyro bias", "gyro bias", "rad/s",
                      "gyro bias {v} rad/s", "gyro bias {v} rad/s")}


def axis(name: str, math: bool = True) -> str:
    """A sweep axis with its unit: ``sig_r`` -> ``range noise $\\sigma_r$ (m)``."""
    plain, tex, unit = AXES.get(name, (name, name, ""))[:3]
    label = tex if math else plain
    return f"{label} ({unit})" if unit else label


def condition(name: str, math: bool = True) -> str:
    """``sig_r=0.5`` -> ``$\\sigma_r$ = 0.5 m``, ``dropout_len=34`` -> ``outage 34 steps``."""
    ax, sep, value = name.partition("=")
    if not sep or ax not in AXES:
        return name
    plain, tex = AXES[ax][3:]
    return (tex if math else plain).format(v=value)


def k(value) -> str:
    """A measurement-update interval for a figure: ``inf`` -> ``$\\infty$``."""
    return r"$\infty$" if str(value) in ("inf", "None") else str(value)


_FIXED_METRICS = {
    "replay_pos": ("replay position RMSE", "m"),
    "replay_head": ("replay heading RMSE", "rad"),
    "closedloop_ct": ("closed-loop cross-track RMSE", "m"),
    "closedloop_ctmax": ("closed-loop max cross-track error", "m"),
    "closedloop_diverged": ("closed-loop divergence fraction", ""),
    "closedloop_effort": (r"closed-loop control effort", r"rad$^2$/s$^2$"),
    "closedloop_recovery": ("closed-loop restricted mean recovery time", "s"),
    "closedloop_pos": ("closed-loop estimate position RMSE", "m"),
    "closedloop_head": ("closed-loop estimate heading RMSE", "rad"),
}
_QUANTITY = {"pos": "position RMSE", "head": "heading RMSE",
             "pospool": "pooled position RMSE", "headpool": "pooled heading RMSE",
             "posmean": "position RMSE averaged over h", "headmean":
             "heading RMSE averaged over h"}


def metric(name: str, unit: bool = True) -> str:
    """An offline or closed-loop score as an axis label (with its unit)."""
    from wmbench.runs.kinds.rollout import parse_rollout

    if name in _FIXED_METRICS:
        label, u = _FIXED_METRICS[name]
    else:
        parsed = parse_rollout(name)
        if parsed is None:
            return name
        q, H, kk, mode = parsed
        what = ("policy-coupled" if mode == "policy" else "measurement-free" if kk is None
                else f"measurement-updated (k = {kk})")
        label = f"{what} rollout {_QUANTITY.get(q, q)} at H = {H}"
        u = "rad" if "head" in q else "m"
    return f"{label} ({u})" if unit and u else label
