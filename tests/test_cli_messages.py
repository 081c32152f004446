"""What ``mgcosim`` says: a shortened run, its error messages and ``--version``.

The error paths (bad files, bad values, bad flags) are run through the CLI and every message
is grepped for Python reprs; the reference for ``--version`` is read from the source tree
(pyproject.toml) and from the built files themselves (the FMUs' modelDescription.xml, the
core library's bytes and its ELF ``.comment`` section as ``readelf`` prints it).
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from orchestrator.cli import main as cli_main
from orchestrator.cosim import fmus

ROOT = Path(__file__).resolve().parents[1]
SINGLE_EVENT = ROOT / "scenarios" / "single_event.toml"

#: what a Python repr looks like in a message: objects, paths, numpy scalars, classes,
#: containers, OSError's "[Errno N]" and tracebacks
REPR = re.compile(
    r"Event\(|Operation\(|Scenario\(|PosixPath\(|WindowsPath\(|np\.float64\(|np\.|numpy\.|"
    r"array\(|dtype|<class|<function|object at 0x|Traceback|\[Errno|\['|\{'"
)


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``mgcosim argv`` in this process: (exit status, stdout, stderr)."""
    try:
        code = cli_main(argv)
    except SystemExit as exc:  # argparse's errors and --version
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


# ----------------------------------------------------------------------------- --stop


def test_stop_before_the_operations_runs_that_part_and_names_what_it_leaves_out(tmp_path, capsys):
    """single_event.toml has TSW4 closing at 5 s and SSW1 opening at 15 s: --stop 3 runs
    0-3 s, says in one line that both fall outside, and exits 0."""
    out = tmp_path / "d"
    code, stdout, err = _cli(
        ["run", str(SINGLE_EVENT), "--stop", "3", "--out", str(out), "--no-progress"], capsys
    )
    assert code == 0, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert "close TSW4 at 5 s" in line and "open SSW1 at 15 s" in line, line
    assert "3 s" in line and not REPR.search(line)
    data = pd.read_parquet(out / "results.parquet")
    assert data["time"].iloc[-1] == pytest.approx(3.0)
    m = json.loads((out / "metrics.json").read_text())
    assert m["ok"] and m["stop_time_s"] == 3.0
    # metrics.md says what the run left out; no operation in it: no dT_set ("-", not nan)
    md = (out / "metrics.md").read_text()
    assert "left out: close TSW4 at 5 s, open SSW1 at 15 s" in md, md
    assert "| dT_set | - |" in md and "nan" not in md, md


def test_stop_between_operations_keeps_the_earlier_one(tmp_path, capsys):
    """--stop 6 keeps TSW4 at 5 s (the run shows it: the frequency leaves 60 Hz after 5 s)
    and leaves out SSW1 at 15 s only."""
    out = tmp_path / "d"
    code, _, err = _cli(
        ["run", str(SINGLE_EVENT), "--stop", "6", "--out", str(out), "--no-progress"], capsys
    )
    assert code == 0, err
    line = err.strip()
    assert "open SSW1 at 15 s" in line and "TSW4" not in line, line
    data = pd.read_parquet(out / "results.parquet").set_index("time")
    df_hz = (data["sup.f_coi"] - 1.0).abs() * 60.0
    assert df_hz.loc[:4.99].max() < 1e-6  # flat before the operation
    assert df_hz.loc[5.0:].max() > 0.05  # TSW4 closed at 5 s


# ----------------------------------------------------------------------------- errors


def _bad_files(tmp: Path) -> dict[str, Path]:
    files = {
        "toml": "name = [\n",
        "unknown_field": 'name = "x"\nnmae = 1\n',
        "case": "case = 7\n",
        "switch": 'stop_time = 1.0\n[[operation]]\ntime = 0.5\nswitch = "NOPE"\naction = "close"\n',
        "start": 'stop_time = 1.0\nstart_topology = ["NOPE"]\n',
        "microgrid": 'stop_time = 1.0\nmicrogrid = "nothere.toml"\n',
        "sweep_key": f'scenario = "{SINGLE_EVENT}"\nbogus = 1\n[grid]\ne = [0.0]\n',
        "sweep_value": f'scenario = "{SINGLE_EVENT}"\n[grid]\ne = [9.0]\n',
    }
    out = {}
    for name, text in files.items():
        out[name] = tmp / f"{name}.toml"
        out[name].write_text(text)
    (tmp / "blocker").write_text("")
    return out


ERROR_CASES = {
    # bad files
    "run a missing file": ["run", "{tmp}/none.toml", "--out", "{tmp}/o"],
    "run invalid TOML": ["run", "{toml}", "--out", "{tmp}/o"],
    "run an unknown field": ["run", "{unknown_field}", "--out", "{tmp}/o"],
    "run a bad case": ["run", "{case}", "--out", "{tmp}/o"],
    "run an unknown switch": ["run", "{switch}", "--out", "{tmp}/o"],
    "run an unknown start switch": ["run", "{start}", "--out", "{tmp}/o"],
    "run a missing microgrid": ["run", "{microgrid}", "--out", "{tmp}/o"],
    "run into a file": ["run", "{se}", "--stop", "0.01", "--out", "{tmp}/blocker/o"],
    "sweep a missing file": ["sweep", "{tmp}/none.toml", "--out", "{tmp}/o"],
    "sweep an unknown key": ["sweep", "{sweep_key}", "--out", "{tmp}/o"],
    "sweep a bad value": ["sweep", "{sweep_value}", "--out", "{tmp}/o"],
    "ssp export a missing scenario": ["ssp", "export", "{tmp}/o", "--scenario", "{tmp}/no.toml"],
    "fmus system a missing scenario": ["fmus", "system", "{tmp}/no.toml", "{tmp}/o.fmu"],
    "fmus export into a file": ["fmus", "export", "{tmp}/blocker/sub"],
    # bad values
    "run --stop -1": ["run", "{se}", "--stop", "-1", "--out", "{tmp}/o"],
    "run --stop 0": ["run", "{se}", "--stop", "0", "--out", "{tmp}/o"],
    "run --stop nan": ["run", "{se}", "--stop", "nan", "--out", "{tmp}/o"],
    "run --stop inf": ["run", "{se}", "--stop", "inf", "--out", "{tmp}/o"],
    "run --step 0": ["run", "{se}", "--step", "0", "--out", "{tmp}/o"],
    "run --step off the operations": ["run", "{se}", "--step", "0.0003", "--out", "{tmp}/o"],
    "run --delay -1": ["run", "{se}", "--delay", "-1", "--out", "{tmp}/o"],
    "run --delay nan": ["run", "{se}", "--delay", "nan", "--out", "{tmp}/o"],
    "sweep --workers 0": ["sweep", "{sweep_value}", "--out", "{tmp}/o", "--workers", "0"],
    "sweep --run-timeout -1": ["sweep", "{sweep_key}", "--out", "{tmp}/o", "--run-timeout", "-1"],
    "reproduce --workers 0": ["reproduce", "--out", "{tmp}/r", "--workers", "0"],
    # bad flags
    "run --case 9": ["run", "{se}", "--case", "9", "--out", "{tmp}/o"],
    "run --engine rust": ["run", "{se}", "--engine", "rust", "--out", "{tmp}/o"],
    "run --bogus": ["run", "{se}", "--bogus", "--out", "{tmp}/o"],
    "run without --out": ["run", "{se}"],
    "an unknown command": ["bogus"],
}


@pytest.mark.parametrize("argv", list(ERROR_CASES.values()), ids=list(ERROR_CASES))
def test_an_error_is_one_line_without_a_python_repr(tmp_path, capsys, argv):
    files = _bad_files(tmp_path)
    subs = {"tmp": str(tmp_path), "se": str(SINGLE_EVENT), **{k: str(v) for k, v in files.items()}}
    args = [a.format(**subs) for a in argv] + (["--no-progress"] if argv[0] == "run" else [])
    code, _, err = _cli(args, capsys)
    assert code == 2, f"exit {code}: {err}"
    message = [x for x in err.splitlines() if re.match(r"mgcosim( \w+)*: error: ", x)]
    assert len(message) == 1, err  # one line of error (argparse puts its usage above it)
    assert not REPR.search(err), err
    # nothing ran before a bad value was refused
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir()), err


# ----------------------------------------------------------------------------- --version


def _pyproject_version() -> str:
    text = (ROOT / "pyproject.toml").read_text()
    return re.search(r'^version = "(.+?)"', text, re.M).group(1)


def _fmi_versions() -> dict[str, str]:
    """Each built .fmu file's fmiVersion, read from its modelDescription.xml."""
    out = {}
    for path in sorted(fmus.fmu_dir().rglob("*.fmu")):
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml").decode()
        out[str(path.relative_to(fmus.fmu_dir()))] = re.search(r'fmiVersion="([^"]+)"', xml).group(
            1
        )
    return out


def test_version_names_the_package_the_fmus_and_the_core(capsys):
    code, out, err = _cli(["--version"], capsys)
    assert code == 0, err
    assert out.splitlines()[0].startswith(f"mgcosim {_pyproject_version()}"), out
    versions = _fmi_versions()
    assert versions, "no FMUs built"
    for name, v in versions.items():
        kind = Path(name).stem
        line = next(x for x in out.splitlines() if x.startswith(f"FMI {v}"))
        assert kind in line, out
    lib = fmus.fmu_dir() / "mgcore.so"
    sha = hashlib.sha256(lib.read_bytes()).hexdigest()
    core = next(x for x in out.splitlines() if x.startswith("core:"))
    assert sha[:12] in core, out
    if shutil.which("readelf"):
        comment = subprocess.run(
            ["readelf", "-p", ".comment", str(lib)], capture_output=True, text=True
        ).stdout
        compilers = re.findall(r"\]\s+(.+)", comment)
        assert compilers and any(c.strip() in core for c in compilers), (comment, core)
    assert not REPR.search(out)


def test_version_is_also_python_m_orchestrator(tmp_path):
    # run outside the source tree, so -m finds the installed package (Python 3.10 has no -P)
    res = subprocess.run(
        [sys.executable, "-m", "orchestrator", "--version"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"mgcosim {_pyproject_version()}")
