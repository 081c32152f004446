"""The Modelica twin ``modelica/MGCosim`` against the FMUs and independent references.

rumoca (PyPI, an independent Modelica compiler) compiles every model of the package and
simulates every harness in ``MGCosim.Tests``; each unit's harness is then run on the FMU with
fmpy (the harness's time-defined sources become an fmpy ``input`` signal) and both must agree
within 1 % of the response's peak at every output sample:

- SynchronousGenerator: step of the power reference dFR (governor (19) with its ramp limit).
- InverterGenerator: step of dFR (PQ control, (20)); frequency ramp of the terminal voltage
  (PLL, frequency filter T_f, droop 1/n and IRE sK/(sT_f + 1)).
- Supervisor: NR-initiating step into an FFC S_g(s) of (28) and H_i(s) of (29) built from
  Table II; speed ramps into the centre of inertia (13) and the sampled SFC (22)-(23).
- Network: the Network FMU does not exist yet (fmus/Network/model.c is empty), so the small
  network is compared with an independent nodal solve in numpy (ZIP loads, fixed point on the
  load admittances) and, for constant-power loads, with a pandapower power flow.

The response's peak is max |y(t) - y(0)| of the reference run. At an input event (a step of a
harness source) fmpy records the value before the step, so the rumoca value taken there is the
left limit; at every other duplicated time (an internal event) it is the right limit.
"""

from __future__ import annotations

import math
import re
import warnings
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from orchestrator import fmus

rumoca = pytest.importorskip("rumoca")

ROOT = Path(__file__).resolve().parents[1] / "modelica"
PKG = ROOT / "MGCosim"
#: rumoca solver settings for every comparison (its default tolerances are too loose for the
#: lightly damped electromechanical mode of the SG).
CONFIG = dict(rtol=1e-8, atol=1e-10)
#: agreement required between the Modelica twin and the FMU (fraction of the response's peak)
TOL = 0.01
#: classes that are not meant to be simulated alone: their pins are connected by a network
PIN_COMPONENTS = {
    "MGCosim.Network.PiLine",
    "MGCosim.Network.Switch",
    "MGCosim.Network.ZIPLoad",
    "MGCosim.Network.NortonSource",
}


# ---------------------------------------------------------------------------------------------
# the package


def classes() -> list[tuple[str, Path, str]]:
    """Every class file of the package as (qualified name, path, restriction)."""
    out = []
    for path in sorted(PKG.rglob("*.mo")):
        if path.name == "package.mo":
            continue
        rel = path.relative_to(ROOT).with_suffix("")
        text = path.read_text()
        m = re.search(
            r"^(partial\s+)?(model|block|connector|type|record|function)\s+(\w+)", text, re.M
        )
        assert m, path
        out.append((".".join(rel.parts), path, (m.group(1) or "") + m.group(2)))
    return out


def models() -> list[tuple[str, Path]]:
    """Every non-partial model of the package (harnesses included)."""
    return [(n, p) for n, p, kind in classes() if kind == "model"]


def harnesses() -> list[tuple[str, Path]]:
    """Every model of ``MGCosim.Tests``."""
    return [(n, p) for n, p in models() if n.startswith("MGCosim.Tests.")]


@cache
def compiled(name: str):
    """Compile one model with rumoca (a fresh session each: no duplicate-class clash)."""
    path = ROOT.joinpath(*name.split(".")).with_suffix(".mo")
    return rumoca.Session().load(str(path), model=name)


@cache
def simulated(name: str, stop: float, dt: float):
    """Simulate one harness with rumoca at the comparison tolerances."""
    return compiled(name).simulate(t=(0.0, stop), dt=dt, config=rumoca.SimConfig(**CONFIG))


def test_package_layout():
    # OpenIPSL conventions: package.mo + package.order in every folder, one class per file
    # named as the file, the order listing exactly the folder's classes and subpackages
    folders = [PKG, *[p for p in PKG.rglob("*") if p.is_dir()]]
    assert len(folders) >= 9
    for folder in folders:
        assert (folder / "package.mo").is_file(), folder
        order = (folder / "package.order").read_text().split()
        entries = {p.stem for p in folder.glob("*.mo") if p.name != "package.mo"}
        entries |= {p.name for p in folder.iterdir() if p.is_dir()}
        assert sorted(order) == sorted(entries), folder
        parent = ".".join(folder.relative_to(ROOT).parent.parts)
        within = "within;" if folder == PKG else f"within {parent};"
        assert (folder / "package.mo").read_text().startswith(within), folder
    for name, path, _ in classes():
        text = path.read_text()
        decl = re.findall(
            r"^(?:partial\s+)?(?:model|block|connector|type|record|function|package)"
            r"\s+(\w+)",
            text,
            re.M,
        )
        assert decl == [path.stem], (path, decl)
        assert text.startswith(f"within {name.rsplit('.', 1)[0]};"), path
    # no Modelica Standard Library anywhere
    for path in PKG.rglob("*.mo"):
        assert "Modelica." not in path.read_text(), path


@pytest.mark.parametrize("name", [n for n, _ in models()])
def test_compiles_balanced(name):
    path = ROOT.joinpath(*name.split(".")).with_suffix(".mo")
    errors = [d for d in rumoca.validate(str(path), model=name) if "error" in repr(d).lower()]
    assert not errors, errors
    s = compiled(name).structure()
    assert s.is_balanced and s.n_equations == s.n_unknowns, s
    if name not in PIN_COMPONENTS:
        # a pin component alone leaves its pin voltages free; inside a network it is matched
        assert s.is_matched, s


@pytest.mark.parametrize("name", [n for n, _ in models()])
def test_parameters_have_unit_and_description(name):
    for p in compiled(name).parameters:
        assert p.description, (name, p.name)
        if p.kind == "structural" and p.value is not None and p.unit is None:
            # Integer and Boolean parameters (dimensions, switches) carry no unit
            assert float(p.value).is_integer(), (name, p.name)
            continue
        assert p.unit, (name, p.name)


@pytest.mark.parametrize(
    ("kind", "model", "skip"),
    [
        ("SynchronousGenerator", "MGCosim.Generators.SynchronousGenerator", set()),
        ("InverterGenerator", "MGCosim.Generators.InverterGenerator", set()),
        # the Supervisor's FFC coefficient sets and the COI arrays live in other classes
        (
            "Supervisor",
            "MGCosim.Controls.SecondaryFrequencyControl",
            {"M", "S_rated", "S_num", "S_den", "H_num", "H_den", "op_id"},
        ),
    ],
)
def test_parameter_names_and_defaults_match_fmu(kind, model, skip):
    md = read_model_description(str(fmus.fmu_path(kind)))
    mo = {p.name: p for p in compiled(model).parameters}
    checked = 0
    for v in md.modelVariables:
        if v.causality != "parameter" or v.name == "h_int":  # h_int: the FMU's RK4 sub-step
            continue
        base = v.name.split("[")[0]
        if base in skip:
            continue
        assert base in mo, f"{kind} parameter {v.name} missing in {model}"
        if "[" in v.name:  # rumoca reports no array values (the harness runs use the arrays)
            continue
        start = {"true": 1.0, "false": 0.0}.get(str(v.start), v.start)
        assert mo[base].value == pytest.approx(float(start), rel=1e-15), v.name
        checked += 1
    assert checked >= 6


@pytest.mark.parametrize("name", [n for n, _ in harnesses()])
def test_harness_simulates(name):
    r = simulated(name, 1.0, 0.01)
    assert len(r.time) >= 101 and r.time[-1] == pytest.approx(1.0)
    for n in r.names:
        assert np.all(np.isfinite(r[n])), n


@pytest.mark.parametrize(
    ("name", "unit", "outputs"),
    [
        (
            "MGCosim.Tests.Generators.SynchronousGeneratorPowerStep",
            "sg",
            ["P_e", "Q_e", "P_m", "omega", "I_re", "I_im", "V_t"],
        ),
        (
            "MGCosim.Tests.Generators.InverterGeneratorPowerStep",
            "ig",
            ["P_IG", "Q_IG", "f_meas", "I_re", "I_im", "V_t"],
        ),
    ],
)
def test_flat_run(name, unit, outputs):
    # the harness without its step (tunable override): started from the closed-form
    # operating point, the twin must stay there, delivering P0 + jQ0
    model = compiled(name).with_params(dFR_step=0.0)
    r = model.simulate(t=(0.0, 5.0), dt=0.05, config=rumoca.SimConfig(**CONFIG))
    for n in outputs:
        y = np.asarray(r[f"{unit}.{n}"])
        assert np.ptp(y) < 1e-9, (n, np.ptp(y))
    p = {q.name: q.value for q in compiled(name).parameters}
    p_out, q_out = ("P_e", "Q_e") if unit == "sg" else ("P_IG", "Q_IG")
    assert r[f"{unit}.{p_out}"][0] == pytest.approx(p[f"{unit}.P0"], abs=1e-12)
    assert r[f"{unit}.{q_out}"][0] == pytest.approx(p[f"{unit}.Q0"], abs=1e-12)


# ---------------------------------------------------------------------------------------------
# comparisons


def at(result, name: str, times: np.ndarray, left: tuple[float, ...] = ()) -> np.ndarray:
    """A rumoca result column at ``times`` (linear interpolation between its samples).

    At a duplicated time (an event) the value after the event is used, except at the times in
    ``left`` (input events), where fmpy records the value before the step.
    """
    t = np.asarray(result.time, float)
    y = np.asarray(result[name], float)
    # samples closer than 1e-9 s are one instant (the output grid and the event time differ
    # in the last bit)
    new = np.concatenate([[True], np.diff(t) > 1e-9])
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, len(t) - 1)
    uniq = t[last]
    is_left = np.any(np.abs(uniq[:, None] - np.asarray(left, float)[None, :]) < 1e-9, axis=1)
    pick = np.where(is_left, first, last)
    return np.interp(times, uniq, y[pick])


def deviation(ref: np.ndarray, other: np.ndarray) -> tuple[float, float]:
    """Largest |other - ref| relative to the peak response max|ref - ref[0]|, and the peak."""
    peak = float(np.max(np.abs(ref - ref[0])))
    assert peak > 0.0
    return float(np.max(np.abs(other - ref))) / peak, peak


def check(result, ref, pairs, left=(), report=None):
    """Assert every (rumoca name, reference name) pair within TOL of its response's peak."""
    worst = {}
    for mo_name, ref_name in pairs:
        rel, peak = deviation(ref[ref_name], at(result, mo_name, ref["time"], left))
        worst[ref_name] = rel
        print(f"{ref_name}: max deviation {rel:.3e} of the peak response {peak:.4g}")
    assert all(v <= TOL for v in worst.values()), worst
    return worst


def structured(times, **columns):
    """An fmpy input signal."""
    names = ["time", *columns]
    data = np.column_stack([times, *columns.values()])
    return np.array([tuple(row) for row in data], dtype=[(n, float) for n in names])


def step_signal(stop, t_step, height, name, **const):
    t = np.array([0.0, t_step, t_step, stop])
    y = np.array([0.0, 0.0, height, height])
    return structured(t, **{k: np.full(4, v) for k, v in const.items()}, **{name: y})


@pytest.mark.parametrize(
    ("height", "ramp_limited"),
    [(0.005, True), (0.0002, False)],
    ids=["ramp-limited", "linear"],
)
def test_synchronous_generator_power_step(height, ramp_limited):
    # a large step rides the ramp-rate limit r_l; a small one stays linear, so t_g(s) of (19)
    # shapes it (there a 10 % error in T_1 or T_4 of the twin moves P_m by 4-5 % of its peak)
    name = "MGCosim.Tests.Generators.SynchronousGeneratorPowerStep"
    stop, t_step = 4.0, 0.5
    r = (
        compiled(name)
        .with_params(dFR_step=height)
        .simulate(t=(0.0, stop), dt=0.01, config=rumoca.SimConfig(**CONFIG))
    )
    out = ["P_m", "omega", "P_e", "Q_e", "I_re", "I_im"]
    f = simulate_fmu(
        str(fmus.fmu_path("SynchronousGenerator")),
        stop_time=stop,
        output_interval=0.01,
        output=out,
        input=step_signal(stop, t_step, height, "dFR", V_re=1.0, V_im=0.0),
    )
    check(r, f, [(f"sg.{n}", n) for n in out], left=(t_step,))
    # which regime the comparison covered: dP_m/dt on the machine base against r_l
    p = fmus.start_values("SynchronousGenerator", "parameter")
    k = p["S_rated"] / p["S_base"]
    rate = np.max(np.diff(f["P_m"]) / np.diff(f["time"])) / k
    if ramp_limited:
        assert rate == pytest.approx(p["r_l"], rel=1e-6)
    else:
        assert rate < 0.5 * p["r_l"]
    # and the step is fully delivered at the end (droop is small on a stiff bus)
    assert f["P_m"][-1] - f["P_m"][0] == pytest.approx(height, rel=0.02)


def test_inverter_generator_power_step():
    name = "MGCosim.Tests.Generators.InverterGeneratorPowerStep"
    stop, t_step, height = 2.0, 0.5, 0.01
    r = simulated(name, stop, 0.01)
    f = simulate_fmu(
        str(fmus.fmu_path("InverterGenerator")),
        stop_time=stop,
        output_interval=0.01,
        output=["P_IG", "Q_IG", "I_re", "I_im"],
        input=step_signal(stop, t_step, height, "dFR", V_re=1.0, V_im=0.0),
    )
    check(r, f, [("ig.P_IG", "P_IG"), ("ig.I_re", "I_re")], left=(t_step,))
    # no reactive response to an active-power step: both stay within 1 % of the P peak
    for mo_name, ref_name in [("ig.Q_IG", "Q_IG"), ("ig.I_im", "I_im")]:
        dev = np.abs(at(r, mo_name, f["time"], (t_step,)) - f[ref_name])
        assert np.max(dev) <= TOL * height, ref_name


def test_inverter_generator_frequency_ramp():
    # PLL, T_f filter, droop and IRE; the FMU communicates every 0.1 ms so that its
    # piecewise-constant terminal voltage follows the harness's continuous angle, and both
    # are compared on the 10 ms output grid
    name = "MGCosim.Tests.Generators.InverterGeneratorFrequencyRamp"
    stop, t0, t1, a = 3.0, 0.5, 1.5, -0.01
    r = simulated(name, stop, 0.01)
    t = np.linspace(0.0, stop, int(round(stop / 1e-4)) + 1)
    tau = np.clip(t - t0, 0.0, t1 - t0)
    phi = 2 * math.pi * 60.0 * a * (tau**2 / 2 + tau * np.maximum(t - t1, 0.0))
    out = ["P_IG", "Q_IG", "I_re", "I_im", "f_meas"]
    f = simulate_fmu(
        str(fmus.fmu_path("InverterGenerator")),
        stop_time=stop,
        output_interval=1e-4,
        output=out,
        input=structured(t, V_re=np.cos(phi), V_im=np.sin(phi)),
    )
    f = f[::100]
    assert f["time"][1] == pytest.approx(0.01)
    check(r, f, [(f"ig.{n}", n) for n in ["f_meas", "P_IG", "I_re", "I_im"]])
    # the reactive power has no response to a frequency ramp: within 1 % of the P peak
    p_peak = np.max(np.abs(f["P_IG"] - f["P_IG"][0]))
    assert np.max(np.abs(at(r, "ig.Q_IG", f["time"]) - f["Q_IG"])) <= TOL * p_peak
    # closed forms at the end: f_meas = 1 + a (t1 - t0); droop + IRE gone back to droop only
    p = fmus.start_values("InverterGenerator", "parameter")
    k = p["S_rated"] / p["S_base"]
    assert f["f_meas"][-1] == pytest.approx(1 + a * (t1 - t0), abs=1e-6)
    assert f["P_IG"][-1] - f["P_IG"][0] == pytest.approx(-a * (t1 - t0) / p["n"] * k, rel=1e-3)


def ffc_coefficients():
    """S_g(s) (28) and H_i(s) (29) for p(s) = 0.2/(0.2 s + 1), Table II (ascending powers)."""
    P = np.polynomial.polynomial
    sg = fmus.start_values("SynchronousGenerator", "parameter")
    ig = fmus.start_values("InverterGenerator", "parameter")
    su = fmus.start_values("Supervisor", "parameter")
    T_L, T_H, T_E = su["T_L"], su["T_H"], ig["T_E"]
    alpha, beta, gamma = su["alpha[1]"], su["beta[1]"], su["gamma[1]"]
    p_num, p_den = [0.2], [1.0, 0.2]
    tg_num = P.polymul([1, sg["T3"]], [1, sg["T4"]])
    tg_den = P.polymul(P.polymul([1, sg["T1"], sg["T1"] * sg["T2"]], [1, sg["T5"]]), [1, sg["T6"]])
    s_num = alpha * P.polymul(p_num, tg_den)
    s_den = P.polymul(P.polymul([1, T_L], p_den), tg_num)
    h_num = P.polymul(P.polymul([beta, beta * T_H + T_L * gamma], [1, T_E]), p_num)
    h_den = P.polymul(P.polymul([1, T_H], [1, T_L]), p_den)
    return s_num, s_den, h_num, h_den


def test_feedforward_filter_step():
    name = "MGCosim.Tests.Controls.FeedforwardFilterStep"
    stop, t_nr = 3.0, 0.5
    s_num, s_den, h_num, h_den = ffc_coefficients()
    start = {}
    for label, num, den in [("S", s_num, s_den), ("H", h_num, h_den)]:
        start |= {f"{label}_num[1,1,{c + 1}]": v for c, v in enumerate(num)}
        start |= {f"{label}_den[1,1,{c}]": v for c, v in enumerate(den) if c > 0}
    r = simulated(name, stop, 0.01)
    f = simulate_fmu(
        str(fmus.fmu_path("Supervisor")),
        stop_time=stop,
        output_interval=0.01,
        start_values=start,
        output=["ffc_sg[1]", "ffc_ig[1]"],
        input=step_signal(stop, t_nr, 1.0, "nr[1]"),
    )
    check(r, f, [("ffc_S.y", "ffc_sg[1]"), ("ffc_H.y", "ffc_ig[1]")], left=(t_nr,))
    # final values S(0) = alpha p(0) and H(0) = beta p(0) (t_g(0) = v_i(0) = 1)
    # (still settling with T_L = 0.58 s at t = 3 s, hence the 6 % band)
    assert f["ffc_sg[1]"][-1] == pytest.approx(s_num[0], rel=0.06)
    assert f["ffc_ig[1]"][-1] == pytest.approx(h_num[0], rel=0.06)


def test_secondary_frequency_control_ramp():
    # COI (13) of four SGs with different M, sampled SFC shares of (22)-(23); the FMU
    # communicates every 0.1 ms (its speed inputs are held over a step), compared every 10 ms
    name = "MGCosim.Tests.Controls.SecondaryFrequencyControlRamp"
    stop, t0, t1 = 3.0, 0.25, 1.25
    a = [-0.01, -0.008, -0.012, -0.006]
    r = simulated(name, stop, 0.01)
    t = np.array([0.0, t0, t1, stop])
    tau = np.clip(t - t0, 0.0, t1 - t0)
    inp = structured(t, **{f"omega[{g + 1}]": 1.0 + a[g] * tau for g in range(4)})
    out = ["df", *[f"sfc_sg[{g}]" for g in range(1, 5)], *[f"sfc_ig[{i}]" for i in range(1, 5)]]
    f = simulate_fmu(
        str(fmus.fmu_path("Supervisor")),
        stop_time=stop,
        output_interval=1e-4,
        start_values={"M[3]": 2.5, "M[4]": 1.5},
        output=out,
        input=inp,
    )
    f = f[::100]
    pairs = [("coi.df", "df")] + [(f"sfc.{n}", n) for n in out[1:]]
    check(r, f, pairs)
    # the shares are held between samples: constant on (0.5, 1.0)
    held = f["sfc_sg[1]"][(f["time"] > 0.505) & (f["time"] < 0.995)]
    assert np.ptp(held) == 0.0 and held[0] != 0.0


# ---------------------------------------------------------------------------------------------
# the small network

S_BASE, V_BASE, F0 = 2.92, 4.8, 60.0
LINES = [(0, 1, 0.03, 0.02, 0.0005), (1, 2, 0.02, 0.015, 0.0004)]  # buses 1..4 -> 0..3
LOADS = {1: (0.08, 0.025), 2: (0.06, 0.02), 3: (0.1, 0.03)}
Y_N = complex(0.35958904109589046, -1.0787671232876712)
E_SG = 1.08 * np.exp(0.15j)
I_IG = 0.06 * np.exp(-0.1j)


def nodal_solve(closed: bool, zip_=(1.4, -2.0, 1.6), v_lo=0.7) -> np.ndarray:
    """Bus voltages of the small network by a nodal solve with a fixed point on the loads.

    The switch is ideal: when closed, buses 3 and 4 are one node; when open, bus 4 holds its
    load only (its constant-impedance fallback) and no source, so its voltage is zero.
    """
    z, i, p = zip_
    y = np.zeros((4, 4), complex)
    for a, b, r, x, bsh in LINES:
        ys = 1 / complex(r, x)
        y[a, a] += ys + 0.5j * bsh
        y[b, b] += ys + 0.5j * bsh
        y[a, b] -= ys
        y[b, a] -= ys
    y[0, 0] += Y_N
    inj = np.array([Y_N * E_SG, I_IG, 0.0, 0.0])
    v = np.ones(4, complex)
    for _ in range(200):
        yt = y.copy()
        for k, (pl, ql) in LOADS.items():
            vc = max(abs(v[k]), v_lo)
            f = z + i / vc + p / vc**2
            kk = 2 if (k == 3 and closed) else k
            yt[kk, kk] += complex(pl * f, -ql * f)
        if closed:
            vn = np.linalg.solve(yt[:3, :3], inj[:3])
            vn = np.append(vn, vn[2])
        else:
            vn = np.linalg.solve(yt, inj)
        if np.max(np.abs(vn - v)) < 1e-14:
            return vn
        v = vn
    raise AssertionError("fixed point did not converge")


def pandapower_solve(closed: bool) -> np.ndarray:
    """Bus voltage magnitudes of the small network with constant-power loads by pandapower.

    The SG Norton source is its Thevenin equivalent (ext_grid at E behind 1/Y_N); the IG
    current source is an sgen whose power V conj(I) is iterated to a fixed point.
    """
    pp = pytest.importorskip("pandapower")
    z_b = V_BASE**2 / S_BASE
    net = pp.create_empty_network(sn_mva=S_BASE, f_hz=F0)
    bus = [pp.create_bus(net, vn_kv=V_BASE) for _ in range(5)]
    pp.create_ext_grid(net, bus[0], vm_pu=abs(E_SG), va_degree=math.degrees(np.angle(E_SG)))
    z_n = 1 / Y_N
    pp.create_impedance(net, bus[0], bus[1], rft_pu=z_n.real, xft_pu=z_n.imag, sn_mva=S_BASE)
    for a, b, r, x, bsh in LINES:
        pp.create_line_from_parameters(
            net,
            bus[a + 1],
            bus[b + 1],
            length_km=1.0,
            r_ohm_per_km=r * z_b,
            x_ohm_per_km=x * z_b,
            c_nf_per_km=bsh / z_b / (2 * math.pi * F0) * 1e9,
            max_i_ka=1.0,
        )
    pp.create_switch(net, bus[3], bus[4], et="b", closed=closed)
    for k, (pl, ql) in LOADS.items():
        pp.create_load(net, bus[k + 1], p_mw=pl * S_BASE, q_mvar=ql * S_BASE)
    sgen = pp.create_sgen(net, bus[2], p_mw=0.0, q_mvar=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(100):
            pp.runpp(net, numba=False, tolerance_mva=1e-11)
            res = net.res_bus
            v2 = res.vm_pu[bus[2]] * np.exp(1j * math.radians(res.va_degree[bus[2]]))
            s2 = v2 * np.conj(I_IG) * S_BASE
            old = complex(net.sgen.p_mw[sgen], net.sgen.q_mvar[sgen])
            if abs(s2 - old) < 1e-12:
                return net.res_bus.vm_pu.fillna(0.0).to_numpy()[1:]
            net.sgen.loc[sgen, "p_mw"] = s2.real
            net.sgen.loc[sgen, "q_mvar"] = s2.imag
    raise AssertionError("pandapower fixed point did not converge")


def network_reference(times, t_close, solve):
    before, after = solve(False), solve(True)
    return np.where((times >= t_close)[:, None], after[None, :], before[None, :])


@pytest.mark.parametrize(
    ("name", "reference"),
    [
        ("MGCosim.Tests.Network.SmallNetworkSwitchClose", "nodal ZIP"),
        ("MGCosim.Tests.Network.SmallNetworkConstantPowerSwitchClose", "pandapower"),
    ],
)
def test_small_network_switch_close(name, reference):
    stop, t_close = 1.0, 0.5
    r = simulated(name, stop, 0.01)
    times = np.linspace(0.0, stop, 101)
    if reference == "nodal ZIP":
        v = network_reference(times, t_close, nodal_solve)
        vmag = np.abs(v)
    else:
        vmag = network_reference(times, t_close, pandapower_solve)
        v = network_reference(times, t_close, lambda c: nodal_solve(c, (0.0, 0.0, 1.0)))
        # the two references agree with each other first
        assert np.max(np.abs(np.abs(v) - vmag)) < 1e-9
    ref = {"time": times}
    ref |= {f"Vmag[{k + 1}]": vmag[:, k] for k in range(4)}
    ref |= {"V_re[1]": v[:, 0].real, "V_im[1]": v[:, 0].imag}
    ref |= {"V_re[2]": v[:, 1].real, "V_im[2]": v[:, 1].imag}
    worst = check(r, ref, [(f"net.{n}", n) for n in ref if n != "time"])
    # the switch energizes bus 4 at once, and it was dead before
    assert np.all(vmag[times < t_close, 3] == 0.0) and np.all(vmag[times >= t_close, 3] > 0.9)
    # an algebraic network: the twin is exact to the solver tolerance, far inside 1 %
    assert max(worst.values()) < 1e-6
    # load power at the reference voltages: ZIP sum over the energized loads
    if reference == "nodal ZIP":
        z, i, p = 1.4, -2.0, 1.6
        vm = vmag[-1]
        p_load = sum(pl * (z * vm[k] ** 2 + i * vm[k] + p) for k, (pl, _) in LOADS.items())
        assert at(r, "net.P_load", times)[-1] == pytest.approx(p_load, rel=1e-9)
