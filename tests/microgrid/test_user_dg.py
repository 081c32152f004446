"""A user's own DG in the microgrid (orchestrator/microgrid/user_dg.py): ``fmu = "path.fmu"``
in a ``[[dg]]`` of a microgrid file, checked against the terminal contract of
docs/feeders.md when the file is read.

References: the built-in kind's own run (the InverterGenerator FMU given as a user's FMU gives
the run of ``kind = "IG"`` bit for bit, both engines, case 1 with its FFC design); a DG built
by another toolchain at test time (pythonfmu, tests/third_party_fmus/pydg2.py) that starts
in equilibrium from the power flow (a flat run before the operation, |df| <= 1e-9 Hz) and
whose FFC cuts df_pk; one-line errors ``FILE: n-th [[dg]] (NAME) FIELD: PROBLEM (WHAT TO
DO)`` naming the FMU and the variable for FMUs that break the contract.
"""

from __future__ import annotations

import re
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cosim import fmus
from orchestrator.microgrid import feeder

ROOT = Path(__file__).resolve().parents[2]
CIGRE = ROOT / "scenarios" / "feeders" / "cigre_mv.toml"
RESTORATION = ROOT / "scenarios" / "feeders" / "cigre_mv_restoration.toml"
HERE = ROOT / "tests" / "third_party_fmus"
IG1 = 'name = "IG1"\nbus = "Bus 7"                   # replaces the 1.5 MW wind park there\n'
warnings.filterwarnings("ignore", message=".*numba.*")


def _microgrid(folder: Path, ig1: str) -> Path:
    """cigre_mv.toml with IG1's table (after its name and bus) given by ``ig1``."""
    text = CIGRE.read_text()
    old = IG1 + 'kind = "IG"\n'
    assert old in text
    path = folder / "mg.toml"
    path.write_text(text.replace(old, IG1 + ig1))
    return path


def _edited_fmu(dest: Path, edit) -> Path:
    """A copy of the built InverterGenerator FMU with its modelDescription.xml edited."""
    src = fmus.fmu_path("InverterGenerator")
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                new = edit(data.decode())
                assert new != data.decode()
                data = new.encode()
            zout.writestr(item, data)
    return dest


def _variable(name: str, change):
    """An edit of the ScalarVariable ``name`` (its whole element)."""

    def edit(text: str) -> str:
        m = re.search(rf'<ScalarVariable name="{name}".*?</ScalarVariable>', text, re.S)
        return text[: m.start()] + change(m.group(0)) + text[m.end() :]

    return edit


def _index(text: str, name: str) -> int:
    """The 1-based index of ScalarVariable ``name`` (ModelStructure's numbering)."""
    names = re.findall(r'<ScalarVariable name="([^"]+)"', text)
    return names.index(name) + 1


def _feedthrough(text: str) -> str:
    """I_re declared to depend on V_re directly."""
    i, v = _index(text, "I_re"), _index(text, "V_re")
    return re.sub(rf'(<Unknown index="{i}" dependencies=")', rf"\g<1>{v} ", text, count=1)


BAD = {
    "missing file": ('fmu = "none.fmu"\nkind = "IG"\n', None, "fmu: none.fmu does not exist ("),
    "not an FMU": ('fmu = "dg.fmu"\nkind = "IG"\n', "garbage", "dg.fmu is not an FMU"),
    "missing variable": (
        'fmu = "dg.fmu"\nkind = "IG"\n',
        _variable("I_im", lambda s: s.replace('name="I_im"', 'name="I_imag"')),
        "dg.fmu has no variable I_im (a DG FMU needs I_im, a Real output",
    ),
    "wrong type": (
        'fmu = "dg.fmu"\nkind = "IG"\n',
        _variable(
            "V_re",
            lambda s: s.replace('<Real unit="1" start="1.0"/>', '<Integer start="1"/>').replace(
                'variability="continuous"', 'variability="discrete"'
            ),
        ),
        "dg.fmu: V_re is Integer (the contract's V_re is a Real, an FMI 3.0 Float64)",
    ),
    "wrong causality": (
        'fmu = "dg.fmu"\nkind = "IG"\n',
        _variable(
            "dFR",
            lambda s: s.replace('causality="input"', 'causality="local"').replace(
                ' start="0.0"', ""
            ),
        ),
        "dg.fmu: dFR has causality local (the contract's dFR is input)",
    ),
    "no Norton admittance": (
        'fmu = "dg.fmu"\nkind = "IG"\n',
        _variable("B_N", lambda s: s.replace('name="B_N"', 'name="B_Norton"')),
        "dg.fmu has no variable B_N",
    ),
    "direct feedthrough": (
        'fmu = "dg.fmu"\nkind = "IG"\n',
        _feedthrough,
        "dg.fmu: I_re depends directly on V_re",
    ),
    "SG without omega": ('fmu = "dg.fmu"\nkind = "SG"\n', "copy", "dg.fmu has no variable omega"),
    "mapped to nothing": (
        'fmu = "dg.fmu"\nkind = "IG"\nvariables = { I_re = "Iout_re" }\n',
        "copy",
        "(IG1) variables.I_re: dg.fmu has no variable 'Iout_re'",
    ),
    "mapped name unknown": (
        'fmu = "dg.fmu"\nkind = "IG"\nvariables = { I_x = "I_re" }\n',
        "copy",
        "variables.I_x: is not a variable of the contract",
    ),
    "parameter it lacks": (
        'fmu = "dg.fmu"\nkind = "IG"\nparameters = { B_f = 0.1 }\n',
        "copy",
        "parameters.B_f: is not a parameter of dg.fmu",
    ),
    "builder's parameter": (
        'fmu = "dg.fmu"\nkind = "IG"\nparameters = { P0 = 0.1 }\n',
        "copy",
        "parameters.P0: is set by the builder",
    ),
    "no kind, no response": (
        'fmu = "dg.fmu"\nrole = "IG"\n',
        "copy",
        "a DG with an fmu and no kind needs role and response",
    ),
    "bad role": (
        'fmu = "dg.fmu"\nrole = "PV"\nresponse = { num = [1.0], den = [0.03, 1.0] }\n',
        "copy",
        "role: 'PV' is not a role (SG or IG)",
    ),
    "improper response": (
        'fmu = "dg.fmu"\nrole = "IG"\nresponse = { num = [1.0, 0.0, 0.0], den = [0.03, 1.0] }\n',
        "copy",
        "response: num [1.0, 0.0, 0.0] / den [0.03, 1.0] is not a proper transfer function",
    ),
    "kind and response": (
        'fmu = "dg.fmu"\nkind = "IG"\nresponse = { num = [1.0], den = [0.03, 1.0] }\n',
        "copy",
        "give kind, or role and response, not both",
    ),
    "mode": ('fmu = "dg.fmu"\nkind = "IG"\nmode = "PV"\n', "copy", "mode: is a setting of"),
}


@pytest.mark.parametrize("what", sorted(BAD))
def test_a_bad_dg_fmu_is_one_line_naming_the_fmu_and_the_variable(tmp_path, what):
    ig1, fmu, message = BAD[what]
    if fmu == "garbage":
        (tmp_path / "dg.fmu").write_bytes(b"not a zip file")
    elif fmu == "copy":
        shutil.copy(fmus.fmu_path("InverterGenerator"), tmp_path / "dg.fmu")
    elif fmu is not None:
        _edited_fmu(tmp_path / "dg.fmu", fmu)
    path = _microgrid(tmp_path, ig1)
    with pytest.raises(feeder.FeederError) as err:
        feeder.load(path)
    text = str(err.value)
    print(f"{what}: {text}")
    assert "\n" not in text
    assert text.startswith("mg.toml: 3rd [[dg]] (IG1)"), text
    assert message in text, text


# ------------------------------------------------------------------ runs


def _scenario(mg: Path, **changes):
    from orchestrator.microgrid import scenario

    base = scenario.load(RESTORATION)
    return base.with_changes(microgrid=str(mg), operations=base.operations[:1], **changes)


def test_the_built_in_ig_as_a_user_fmu_gives_the_kind_s_run_bit_for_bit(tmp_path):
    """IG1 as ``fmu = <the InverterGenerator FMU>`` beside ``kind = "IG"``: case 1 (the FFC
    designed from the kind's model and delivered) in both engines equals the built-in
    kind's run to the last bit."""
    from orchestrator.analysis import ffc

    path = fmus.fmu_path("InverterGenerator")
    mg = _microgrid(tmp_path, f'fmu = "{path}"\nkind = "IG"\n')
    user = feeder.load(mg).model.dgs[2]
    assert user.fmu is not None and Path(user.fmu.path) == path and user.fmu.rotating
    for engine in ("compiled", "python"):
        runs = {}
        for name, file in (("kind", CIGRE), ("fmu", mg)):
            scn = _scenario(file, case=1, stop_time=6.0, engine=engine)
            r = ffc.run_with_ffcs(scn)
            assert r.ok, r.error
            runs[name] = r.data
        assert "ig1.P_IG" in runs["fmu"] and "sup.ffc_ig[1]" in runs["fmu"]
        pd.testing.assert_frame_equal(runs["fmu"], runs["kind"], check_exact=True)
        print(f"{engine}: {runs['fmu'].shape[0]} rows x {runs['fmu'].shape[1]} columns equal")


@pytest.fixture(scope="module")
def pydg(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "pydg2.py", dest=tmp_path_factory.mktemp("pydg"))


def test_a_pythonfmu_dg_runs_in_the_microgrid_in_cases_1_and_2(tmp_path, pydg):
    """IG1 as a DG FMU of pythonfmu's (droop, first-order power response, a Norton
    admittance B_N = k B_f) beside ``kind = "IG"`` (the FFC design models it as the built-in
    IG): it starts in equilibrium (|df| <= 1e-9 Hz before the operation), its Norton
    admittance is the Network's, the FFC cuts df_pk, and the two engines agree."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder, metrics

    shutil.copy(pydg, tmp_path / "PyDG.fmu")
    mg = _microgrid(tmp_path, 'fmu = "PyDG.fmu"\nkind = "IG"\n')
    loaded = feeder.load(mg)
    dg = loaded.model.dgs[2]
    assert not dg.fmu.rotating  # pythonfmu declares no canInterpolateInputs
    assert "IG1 runs its own FMU PyDG.fmu as an IG (the FFC design models it as the " in str(
        loaded.notes
    )
    out = {}
    for case in (1, 2):
        scn = _scenario(mg, case=case, stop_time=12.0)
        system = builder.build(scn, ffc.sets_for(scn))
        net = next(c for c in system.components if c.name == "net").start
        k = 3.0 / 56.0  # S_rated / S_base of IG1
        assert net["G_N[3]"] == 0.0 and net["B_N[3]"] == pytest.approx(k * 0.05, rel=1e-15)
        r = ffc.run_with_ffcs(scn)
        assert r.ok, r.error
        before = r.data.loc[r.data.index < scn.operations[0].time, "sup.df"].to_numpy()
        flat = float(np.max(np.abs(before))) * 50.0
        assert flat <= 1e-9, f"case {case}: |df| = {flat:.3g} Hz before the operation"
        assert {"ig1.P_IG", "ig1.Q_IG", "ig1.f_meas"} <= set(r.data.columns)
        out[case] = metrics.compute(r.data, f0=50.0, operations=[scn.operations[0].time])
        if case == 2:  # the Python engine hosts it too, to the last bit
            ref = ffc.run_with_ffcs(scn.with_changes(engine="python"))
            pd.testing.assert_frame_equal(r.data, ref.data, check_exact=True)
    for case in (1, 2):
        print(f"pythonfmu DG as IG1, case {case}: df_pk {out[case]['df_pk']:.6g} Hz, "
              f"dPIG_rms {out[case]['dPIG_rms']:.4g} pu")  # fmt: skip
    assert out[1]["df_pk"] < 0.5 * out[2]["df_pk"]


def test_a_variables_table_maps_the_fmu_s_own_names(tmp_path):
    """The InverterGenerator FMU with its terminal variables renamed in modelDescription.xml
    (the binary is the same: value references are unchanged), mapped back by ``variables``:
    the run equals the kind's bit for bit, and the results use the contract's names."""
    from orchestrator.analysis import ffc

    renames = {"I_re": "Iout_re", "V_im": "Vt_im", "dFR": "p_sec", "P_IG": "P_out"}

    def edit(text: str) -> str:
        for old, new in renames.items():
            text = text.replace(f'name="{old}"', f'name="{new}"')
        return text

    _edited_fmu(tmp_path / "renamed.fmu", edit)
    table = ", ".join(f'{k} = "{v}"' for k, v in renames.items())
    mg = _microgrid(tmp_path, f'fmu = "renamed.fmu"\nkind = "IG"\nvariables = {{ {table} }}\n')
    runs = {}
    for name, file in (("kind", CIGRE), ("fmu", mg)):
        r = ffc.run_with_ffcs(_scenario(file, case=2, stop_time=6.0))
        assert r.ok, r.error
        runs[name] = r.data
    assert "ig1.P_IG" in runs["fmu"] and "ig1.P_out" not in runs["fmu"]
    pd.testing.assert_frame_equal(runs["fmu"], runs["kind"], check_exact=True)


OWN = 'fmu = "PyDG.fmu"\nrole = "IG"\nresponse = {{ num = [1.0], den = {den}, droop = 0.1 }}\n'


def test_a_dg_given_by_its_power_response(tmp_path, pydg):
    """The pythonfmu DG with ``role = "IG"`` and its power response instead of a kind: the
    FFC design takes (29) with that response.  Given as (20)'s coefficients 1/(s T_E + 1)
    with T_E and n of Table II, the FFCs are those of the built-in IG's design (the static
    load model: p = Delta P_L of two power flows shared by droop); another response gives
    other FFCs; the network load model, which linearizes every DG as its kind, refuses it
    by name; case 1 runs and its FFC cuts df_pk."""
    from orchestrator.analysis import ffc, mgmodel
    from orchestrator.microgrid import builder, metrics

    models, sets, files = {}, {}, {}
    for name, ig1 in (
        ("kind", 'fmu = "PyDG.fmu"\nkind = "IG"\n'),
        ("(20)", OWN.format(den="[0.03, 1.0]")),
        ("slow", OWN.format(den="[0.3, 1.0]")),
    ):
        folder = tmp_path / name.strip("()")
        folder.mkdir()
        shutil.copy(pydg, folder / "PyDG.fmu")
        mg = files[name] = _microgrid(folder, ig1)
        scn = _scenario(mg, case=1, stop_time=12.0, ffc__load_model="static")
        model = models[name] = builder.microgrid_of(scn)
        start = builder.start_topology(model, scn.start_topology)
        before, after = ffc.operation_states(model, start, scn.operations)[0]
        sets[name] = ffc.design_coefficients(model, before, after, 1, "static")
    for a, b in zip(sets["(20)"].H, sets["kind"].H, strict=True):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-12)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-12)
    # 1 / v_i puts the response's denominator in the FFC's numerator
    assert not np.allclose(sets["slow"].H[0][0], sets["kind"].H[0][0])
    with pytest.raises(mgmodel.OperationError, match="IG1 is a user's FMU given by its power"):
        ffc.design_coefficients(models["(20)"], before, after, 1, "network")
    r = {
        case: ffc.run_with_ffcs(
            _scenario(files["(20)"], case=case, stop_time=12.0, ffc__load_model="static")
        )
        for case in (1, 2)
    }
    assert r[1].ok and r[2].ok, (r[1].error, r[2].error)
    pk = {c: metrics.compute(r[c].data, f0=50.0, operations=[5.0])["df_pk"] for c in r}
    print(f"pythonfmu DG by its response (static load model): df_pk case 1 {pk[1]:.6g} Hz, "
          f"case 2 {pk[2]:.6g} Hz")  # fmt: skip
    assert pk[1] < 0.5 * pk[2]


def test_an_fmi3_dg_fmu_among_the_fmi2_units(tmp_path):
    """IG1 as the project's FMI 3.0 InverterGenerator FMU beside the FMI 2.0 units: its
    G_N, B_N read through FMI 3.0, the phasor extrapolation through Intermediate Update; case
    1's COI frequency within 1e-9 Hz of the kind's FMI 2.0 run."""
    from orchestrator.analysis import ffc
    from orchestrator.microgrid import builder

    path = fmus.fmu_path("InverterGenerator", 3)
    mg = _microgrid(tmp_path, f'fmu = "{path}"\nkind = "IG"\n')
    assert feeder.load(mg).model.dgs[2].fmu.rotating
    runs = {}
    for name, file in (("kind", CIGRE), ("fmu", mg)):
        scn = _scenario(file, case=1, stop_time=6.0)
        system = builder.build(scn, ffc.sets_for(scn))
        ig1 = next(c for c in system.components if c.name == "ig1")
        assert (Path(ig1.fmu) == path) == (name == "fmu")
        assert "ig1" in {r.component for r in builder.rotating_inputs(system)}
        r = ffc.run_with_ffcs(scn)
        assert r.ok, r.error
        runs[name] = r.data[builder.F_COI_HZ].to_numpy()
    diff = float(np.max(np.abs(runs["fmu"] - runs["kind"])))
    print(f"FMI 3.0 IG1 among FMI 2.0 units: max |f_coi - f_coi(FMI 2.0 kind)| = {diff:.3g} Hz")
    assert diff <= 1e-9
