"""Turn FFC transfer functions into the Supervisor FMU's coefficient parameters.

The Supervisor FMU (``fmus/Supervisor/``) realizes each feedforward controller S_g(s) (28)
or H_i(s) (29) of operation slot ``j`` from tunable coefficients in ascending powers of s,
with the constant term of the denominator fixed to 1::

    N(s) = S_num[j,g,1] + S_num[j,g,2] s + ... + S_num[j,g,NC+1] s^NC
    D(s) = 1 + S_den[j,g,1] s + ... + S_den[j,g,NC] s^NC

(``H_num``, ``H_den`` for the IGs).  A new set becomes active when the slot's Integer
parameter ``op_id[j]`` changes; the delivery protocol (coefficients, then ``op_id``, then
``nr[j] = 0``; ``nr[j] = 1`` at the operation time) is described in
``fmus/Supervisor/README.md`` and produced in order by :func:`delivery_steps`.

Examples
--------
>>> import control
>>> p = ffc_parameters(control.tf([0.5], [0.2, 1.0]), "sg", 1, 1, nc=2)
>>> p["S_num[1,1,1]"], p["S_den[1,1,1]"], p["S_den[1,1,2]"]
(0.5, 0.2, 0.0)
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from functools import cache

import numpy as np

from orchestrator.cosim import fmus

__all__ = [
    "sizes",
    "tf_coefficients",
    "ffc_parameters",
    "slot_parameters",
    "commit_parameters",
    "delivery_steps",
    "apply_delivery",
    "to_transfer_function",
]

_DG = {"sg": ("S_num", "S_den", "G"), "ig": ("H_num", "H_den", "I")}


@cache
def sizes(fmu=None) -> dict[str, int]:
    """Structural sizes of the built Supervisor FMU, read from its variable names (FMI 3.0:
    its arrays' shapes).

    ``fmu``: the path of another build (one sized for another feeder); default the
    shipped FMU.

    Returns
    -------
    dict
        ``{"G": ..., "I": ..., "NOP": ..., "NC": ...}``.

    Raises
    ------
    orchestrator.cosim.fmus.FmuNotBuiltError
        If the Supervisor FMU is not built.
    """
    from fmpy import read_model_description

    md = read_model_description(str(fmus.fmu_path("Supervisor") if fmu is None else fmu))
    if str(md.fmiVersion).startswith("3"):  # arrays: the sizes are their shapes
        shape = {v.name: v.shape for v in md.modelVariables}
        nop, g, nc = shape["S_den"]
        return {"G": g, "I": shape["H_den"][1], "NOP": nop, "NC": nc}
    names = [v.name for v in md.modelVariables]

    def largest(pattern: str) -> tuple[int, ...]:
        matches = (re.fullmatch(pattern, n) for n in names)
        found = [tuple(int(x) for x in m.groups()) for m in matches if m]
        if not found:  # a size of 0: the FMU has no such array
            return (0, 0, 0)
        return tuple(max(f[k] for f in found) for k in range(len(found[0])))

    nop, g, nc = largest(r"S_den\[(\d+),(\d+),(\d+)\]")
    _, i, _ = largest(r"H_den\[(\d+),(\d+),(\d+)\]")
    return {"G": g, "I": i, "NOP": nop, "NC": nc}


def _num_den(sys) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers) of a SISO system or a (num, den) pair."""
    if isinstance(sys, tuple | list):
        if len(sys) != 2:
            raise TypeError(f"a coefficient pair is (num, den), got {len(sys)} items")
        num, den = sys
    else:
        import control  # only when a control system is given (it loads scipy)

        if isinstance(sys, control.StateSpace):
            sys = control.ss2tf(sys)
        if not isinstance(sys, control.TransferFunction):
            raise TypeError(
                "expected a control.TransferFunction, a control.StateSpace or a (num, den) pair "
                f"of coefficient arrays in descending powers of s, got {type(sys).__name__}"
            )
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError(f"the FFC must be SISO, got {sys.noutputs}x{sys.ninputs}")
        if not sys.isctime():
            raise ValueError("the FFC must be a continuous-time system")
        num, den = sys.num[0][0], sys.den[0][0]
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if num.ndim != 1 or den.ndim != 1:
        raise ValueError("num and den must be 1-D coefficient arrays")
    return num, den


def tf_coefficients(sys, nc: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of one FFC in the Supervisor's representation.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace or (array_like, array_like)
        The SISO, continuous-time filter; a pair is (num, den) in descending powers of s, as
        in numpy and python-control.
    nc : int, optional
        Maximum filter order of the FMU (its ``NC``); by default read from the built FMU.

    Returns
    -------
    num : numpy.ndarray
        ``nc + 1`` numerator coefficients, ascending powers of s (``num[c]`` of s^c).
    den : numpy.ndarray
        ``nc`` denominator coefficients of s^1 .. s^nc (the s^0 coefficient is 1).

    Raises
    ------
    ValueError
        If the filter is not finite, is improper, has an order above ``nc`` (reduce it, e.g.
        with ``control.minreal`` or ``control.balred``), or is not stable (a pole with
        real part >= 0, which includes a zero constant term of the denominator).
    """
    nc = sizes()["NC"] if nc is None else int(nc)
    num, den = _num_den(sys)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError(f"the FFC coefficients are not finite: num = {num}, den = {den}")
    den = np.trim_zeros(den, "f")
    num = np.trim_zeros(num, "f")
    if den.size == 0:
        raise ValueError("the FFC denominator is zero")
    n = den.size - 1
    if num.size - 1 > n:
        raise ValueError(
            f"the FFC is improper: numerator degree {num.size - 1} > denominator degree {n}"
        )
    if n > nc:
        raise ValueError(
            f"the FFC has order {n} but the Supervisor holds at most NC = {nc}; reduce it first "
            "(control.minreal, control.balred)"
        )
    if den[-1] == 0.0:
        raise ValueError("the FFC is not stable: its denominator has a root at s = 0")
    poles = np.roots(den)
    if np.any(poles.real >= 0.0):
        raise ValueError(f"the FFC is not stable: poles {poles[poles.real >= 0.0]}")
    a0 = den[-1]
    out_num = np.zeros(nc + 1)
    out_den = np.zeros(nc)
    asc_num = num[::-1] / a0
    asc_den = den[::-1] / a0
    out_num[: asc_num.size] = asc_num
    out_den[:n] = asc_den[1:]
    if not (np.all(np.isfinite(out_num)) and np.all(np.isfinite(out_den))):
        raise ValueError("the normalized FFC coefficients are not finite")
    return out_num, out_den


def ffc_parameters(sys, dg: str, index: int, slot: int, nc: int | None = None) -> dict[str, float]:
    """Parameters ``{name: value}`` that set the FFC of one DG in one operation slot.

    Every coefficient of that DG and slot is included (zeros too), so an older, longer set is
    fully overwritten.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace or (array_like, array_like) or None
        The filter S_g(s) (``dg="sg"``) or H_i(s) (``dg="ig"``); ``None`` is the zero filter.
    dg : {"sg", "ig"}
        The kind of DG.
    index : int
        The DG's number g or i, 1-based as in the FMU's variable names.
    slot : int
        The operation slot j, 1-based.
    nc : int, optional
        Maximum filter order; by default read from the built FMU.

    Returns
    -------
    dict
        Variable name -> value, e.g. ``{"S_num[1,2,1]": 0.3, ...}``.

    Raises
    ------
    ValueError
        If ``dg`` is unknown, ``index`` or ``slot`` is below 1, or :func:`tf_coefficients`
        rejects the filter.
    """
    if dg not in _DG:
        raise ValueError(f"dg must be 'sg' or 'ig', got {dg!r}")
    if index < 1 or slot < 1:
        raise ValueError(f"index and slot are 1-based, got index={index}, slot={slot}")
    nc = sizes()["NC"] if nc is None else int(nc)
    if sys is None:
        num, den = np.zeros(nc + 1), np.zeros(nc)
    else:
        num, den = tf_coefficients(sys, nc)
    nn, dn, _ = _DG[dg]
    out = {f"{nn}[{slot},{index},{c + 1}]": float(num[c]) for c in range(nc + 1)}
    out.update({f"{dn}[{slot},{index},{c + 1}]": float(den[c]) for c in range(nc)})
    return out


def slot_parameters(
    slot: int,
    sg: Sequence | Mapping[int, object] = (),
    ig: Sequence | Mapping[int, object] = (),
    n_sg: int | None = None,
    n_ig: int | None = None,
    nc: int | None = None,
) -> dict[str, float]:
    """Coefficient parameters of a whole operation slot (every SG and IG).

    Parameters
    ----------
    slot : int
        The operation slot j, 1-based.
    sg, ig : sequence or mapping
        The filters S_g(s) and H_i(s): a sequence in DG order, or a mapping from the 1-based
        DG number to the filter.  DGs not given (or given as ``None``) get the zero filter.
    n_sg, n_ig : int, optional
        Number of SGs and IGs (``G``, ``I``); by default read from the built FMU.
    nc : int, optional
        Maximum filter order; by default read from the built FMU.

    Returns
    -------
    dict
        Variable name -> value for every coefficient of the slot.
    """
    if n_sg is None or n_ig is None or nc is None:
        s = sizes()
        n_sg = s["G"] if n_sg is None else n_sg
        n_ig = s["I"] if n_ig is None else n_ig
        nc = s["NC"] if nc is None else nc
    out: dict[str, float] = {}
    for dg, given, count in (("sg", sg, n_sg), ("ig", ig, n_ig)):
        table = dict(given) if isinstance(given, Mapping) else dict(enumerate(given, start=1))
        extra = set(table) - set(range(1, count + 1))
        if extra:
            raise ValueError(f"no {dg.upper()} number(s) {sorted(extra)}: there are {count}")
        for k in range(1, count + 1):
            out.update(ffc_parameters(table.get(k), dg, k, slot, nc))
    return out


def commit_parameters(slot: int, op: int) -> dict[str, int]:
    """The Integer parameter that commits a slot's coefficient set.

    Parameters
    ----------
    slot : int
        The operation slot j, 1-based.
    op : int
        The operation number; it must differ from the slot's present ``op_id[j]`` (an
        increasing counter of operations is the simplest choice).

    Returns
    -------
    dict
        ``{"op_id[j]": op}``.
    """
    return {f"op_id[{slot}]": int(op)}


def delivery_steps(
    slot: int, op: int, sg: Sequence | Mapping = (), ig: Sequence | Mapping = (), **kw
) -> list[tuple[str, dict]]:
    """The ordered FMI calls that deliver a new operation to a slot (the protocol).

    Parameters
    ----------
    slot : int
        The operation slot j, 1-based.
    op : int
        The new operation number (different from the slot's present one).
    sg, ig : sequence or mapping
        The filters, as for :func:`slot_parameters`.
    **kw
        ``n_sg``, ``n_ig``, ``nc`` as for :func:`slot_parameters`.

    Returns
    -------
    list of (str, dict)
        ``[("Real", coefficients), ("Integer", {"op_id[j]": op}), ("Real", {"nr[j]": 0.0})]``,
        to be applied in this order at one communication point (event).  The master then
        sets ``nr[j] = 1.0`` at the operation time.
    """
    return [
        ("Real", slot_parameters(slot, sg, ig, **kw)),
        ("Integer", commit_parameters(slot, op)),
        ("Real", {f"nr[{slot}]": 0.0}),
    ]


def apply_delivery(fmu, vr: Mapping[str, int], steps: Iterable[tuple[str, dict]]) -> None:
    """Apply :func:`delivery_steps` to an fmpy ``FMU2Slave`` / ``FMU2Model`` instance.

    Parameters
    ----------
    fmu : fmpy.fmi2.FMU2Slave or fmpy.fmi2.FMU2Model
        An initialized Supervisor instance (Co-Simulation: step complete; Model Exchange:
        event mode, after which the importer must read the continuous states again).
    vr : mapping
        Variable name -> value reference (from the model description).
    steps : iterable of (str, dict)
        The output of :func:`delivery_steps`.

    Raises
    ------
    fmpy.fmi2.FMICallException
        If the FMU rejects a call (for example an unstable coefficient set).
    """
    for kind, values in steps:
        refs = [vr[n] for n in values]
        if kind == "Real":
            fmu.setReal(refs, [float(v) for v in values.values()])
        elif kind == "Integer":
            fmu.setInteger(refs, [int(v) for v in values.values()])
        else:
            raise ValueError(f"unknown step type {kind!r}")


def to_transfer_function(
    params: Mapping[str, float], dg: str, index: int, slot: int, nc: int | None = None
):
    """The transfer function that a set of coefficient parameters describes.

    Parameters
    ----------
    params : mapping
        Variable name -> value, holding every coefficient of the DG and slot.
    dg : {"sg", "ig"}
        The kind of DG.
    index, slot : int
        1-based DG number and slot.
    nc : int, optional
        Maximum filter order; by default read from the built FMU.

    Returns
    -------
    control.TransferFunction
    """
    import control

    nc = sizes()["NC"] if nc is None else int(nc)
    nn, dn, _ = _DG[dg]
    num = [params[f"{nn}[{slot},{index},{c + 1}]"] for c in range(nc + 1)]
    den = [1.0] + [params[f"{dn}[{slot},{index},{c + 1}]"] for c in range(nc)]
    num_d = np.trim_zeros(np.array(num[::-1]), "f")
    den_d = np.trim_zeros(np.array(den[::-1]), "f")
    return control.tf(num_d if num_d.size else [0.0], den_d)
