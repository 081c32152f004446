"""The data types of a network model (system per unit).

Nodes, branches, switches, DGs, load areas, PV sites, the model itself, a topology and a
power-flow solution."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchestrator.microgrid.user_dg import UserDG

__all__ = [
    "S_BASE_MVA",
    "V_BASE_KV",
    "F0_HZ",
    "NAME_RE",
    "Node",
    "Branch",
    "Switch",
    "DG",
    "LoadArea",
    "PVSite",
    "NetworkModel",
    "Topology",
    "PowerFlowResult",
]

#: System power base (MVA): the sum of the DG ratings of the test microgrid.
S_BASE_MVA = 2.92
#: System voltage base (kV, line to line).
V_BASE_KV = 4.8
#: Nominal frequency (Hz).
F0_HZ = 60.0

#: What a name (node id, branch, switch, DG, area, PV site) may be.
NAME_RE = re.compile(r"[A-Za-z0-9_.:+\-]{1,31}")


@dataclass(frozen=True)
class Node:
    """A node with its balanced ZIP load (system pu at |V| = 1 pu)."""

    id: str
    p0: float = 0.0
    q0: float = 0.0
    zip_p: tuple[float, float, float] = (0.0, 0.0, 1.0)
    zip_q: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Branch:
    """A pi-model segment: series r + jx, total shunt susceptance b (system pu)."""

    name: str
    from_node: str
    to_node: str
    r: float
    x: float
    b: float
    in_service: bool = True


@dataclass(frozen=True)
class Switch:
    """A switch on a branch (``closed`` states: normal and at the start of the scenario)."""

    name: str
    branch: str
    kind: str
    normal_closed: bool
    initial_closed: bool


@dataclass(frozen=True)
class DG:
    """A distributed generator: ``kind`` is ``synchronous`` or ``inverter``."""

    name: str
    node: str
    kind: str
    s_rated_mva: float
    #: FMU parameter overrides (name, value) of this unit, e.g. from a microgrid file; not
    #: network data, so the resource file does not carry them
    parameters: tuple[tuple[str, float], ...] = ()
    #: a user's own DG FMU (:mod:`orchestrator.microgrid.user_dg`) in place of the kind's;
    #: ``kind`` is then its role.  Not network data either
    fmu: UserDG | None = None


@dataclass(frozen=True)
class LoadArea:
    """A load area (the nodes whose loads are restored or shed together)."""

    name: str
    critical: bool
    nodes: tuple[str, ...]


@dataclass(frozen=True)
class PVSite:
    """A PV injection point (unity power factor).

    ``p_nom``: its steady injection (system pu), the start of the Network's ``P_pv`` input
    and part of the operating point (0 for the test microgrid, whose PV runs only as a
    disturbance profile); not in the resource file (the FMU takes P_pv as an input).
    """

    name: str
    node: str
    p_nom: float = 0.0


@dataclass
class NetworkModel:
    """A balanced network in system per unit, as the Network FMU sees it."""

    name: str
    s_base_mva: float
    v_base_kv: float
    f_hz: float
    nodes: list[Node]
    branches: list[Branch]
    switches: list[Switch]
    dgs: list[DG]
    areas: list[LoadArea]
    pv: list[PVSite] = field(default_factory=list)
    #: the feeder's own bus of every node, in ``nodes`` order: (its index in the source,
    #: e.g. pandapower's ``net.bus`` index, as text; its name); empty when the node ids are
    #: the feeder's names (the test microgrid's IEEE node numbers)
    buses: tuple[tuple[str, str], ...] = ()
    #: what turning the source into this model changed (the upstream grid left out at
    #: islanding, elements a DG replaces, the feeder's normally-open points made ties)
    notes: tuple[str, ...] = ()

    @property
    def z_base(self) -> float:
        """Impedance base in ohm."""
        return self.v_base_kv**2 / self.s_base_mva

    def bus_of(self, k: int) -> tuple[str, str]:
        """The feeder's own bus of node ``k`` (0-based position in ``nodes``): its index in
        the source and its name (both the node id when the model has no ``buses``)."""
        if self.buses:
            return self.buses[k]
        return self.nodes[k].id, self.nodes[k].id

    def node_index(self) -> dict[str, int]:
        """Map node id -> position (the FMU's ``Vmag`` index minus 1)."""
        return {n.id: i for i, n in enumerate(self.nodes)}

    def branch_index(self) -> dict[str, int]:
        """Map branch name -> position."""
        return {b.name: i for i, b in enumerate(self.branches)}

    def initial_switch_states(self) -> tuple[bool, ...]:
        """Switch states at the start of the scenario (True = closed)."""
        return tuple(s.initial_closed for s in self.switches)


@dataclass(frozen=True)
class Topology:
    """One switch configuration of the restoration scenario."""

    label: str
    time_s: float
    closed: tuple[bool, ...]


@dataclass
class PowerFlowResult:
    """A power-flow solution in system per unit (0 at de-energized nodes)."""

    v: np.ndarray  # complex node voltages, model.nodes order
    energized: np.ndarray  # bool per node
    p_dg: np.ndarray  # DG terminal output, model.dgs order
    q_dg: np.ndarray
    p_load: float
    q_load: float
    p_loss: float
    p_pv: float
    net: object = None

    @property
    def p_dg_total(self) -> float:
        """Total DG active output (pu on S_base)."""
        return float(self.p_dg.sum())
