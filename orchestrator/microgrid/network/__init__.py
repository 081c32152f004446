"""The network of a microgrid as data: model, feeder tables, resource file, power flow, twin.

The package builds the balanced positive-sequence model of a feeder from CSV tables (the
IEEE 37-node feeder in ``orchestrator/microgrid/data/ieee37/`` and the microgrid additions in
``orchestrator/microgrid/data/test_mg/``; :mod:`.tables`), writes the resource file that the
Network FMU reads at instantiation (``resources/network.txt``; :mod:`.resource`, which holds
the format), solves its power flow (:mod:`.powerflow`) and builds the same network in
pandapower as the independent reference of the tests (:mod:`.twin`).  The data types are in
:mod:`.model`.

Units: everything in the model is in system per unit on ``s_base_mva`` (2.92 MVA for the
test microgrid, the sum of the DG ratings) and ``v_base_kv`` (4.8 kV line to line); the
impedance base is ``v_base_kv**2 / s_base_mva`` ohm.

The model
---------
* Nodes: the feeder's nodes minus the excluded ones (for the test microgrid the substation
  node 799, with the regulator and the 799-701 segment, and node 775 behind transformer
  XFM-1, which carries no load and is left out).  Each node holds one balanced load: the sum
  of its three delta branches, all loads scaled together so that the nominal total is the
  target (2.5 + j0.8 MVA), ZIP with the same coefficients for every node (Z = 1.4, I = -2.0,
  P = 1.6 for P and Q): ``P(V) = p0 (zp |V|^2 + ip |V| + pp)``.
* Branches: pi-model cable segments with the positive-sequence series impedance
  ``r1 + j x1`` and total shunt susceptance ``b1`` of their configuration times the length.
  Tie switches bring new segments (config and length in ``switches.csv``).  Faulted
  segments (``faults.csv``) are out of service.
* Switches: each sits on one branch; a branch conducts when it is in service and its switch
  (if any) is closed.
* DGs, load areas and PV sites by node.

Examples
--------
>>> from orchestrator.microgrid import network
>>> mg = network.build_test_microgrid()
>>> len(mg.nodes), len(mg.branches), len(mg.switches), len(mg.dgs)
(35, 38, 11, 8)
>>> round(sum(n.p0 for n in mg.nodes) * mg.s_base_mva, 9)
2.5
"""

from orchestrator.microgrid.network.model import (
    DG,
    F0_HZ,
    S_BASE_MVA,
    V_BASE_KV,
    Branch,
    LoadArea,
    NetworkModel,
    Node,
    PowerFlowResult,
    PVSite,
    Switch,
    Topology,
)
from orchestrator.microgrid.network.powerflow import (
    admittance_matrix,
    admittance_matrix_sparse,
    conducting_branches,
    default_norton_admittances,
    dg_loading,
    energized_nodes,
    island_labels,
    load_current,
    norton_currents,
    shared_power_flow,
)
from orchestrator.microgrid.network.resource import (
    RESOURCE_FORMAT,
    RESOURCE_VERSION,
    ResourceError,
    format_resource,
    parse_resource,
    read_resource,
    write_resource,
)
from orchestrator.microgrid.network.tables import (
    DATA_DIR,
    PV_NODES_TEST_MG,
    ZIP_TEST_MG,
    DataError,
    build_feeder,
    build_test_microgrid,
    topologies,
)
from orchestrator.microgrid.network.twin import run_power_flow, solve_pandapower, to_pandapower

__all__ = [
    "admittance_matrix",
    "admittance_matrix_sparse",
    "load_current",
    "DATA_DIR",
    "S_BASE_MVA",
    "V_BASE_KV",
    "F0_HZ",
    "ZIP_TEST_MG",
    "PV_NODES_TEST_MG",
    "RESOURCE_FORMAT",
    "RESOURCE_VERSION",
    "DataError",
    "ResourceError",
    "Node",
    "Branch",
    "Switch",
    "DG",
    "LoadArea",
    "PVSite",
    "NetworkModel",
    "Topology",
    "PowerFlowResult",
    "build_feeder",
    "build_test_microgrid",
    "format_resource",
    "write_resource",
    "parse_resource",
    "read_resource",
    "default_norton_admittances",
    "topologies",
    "conducting_branches",
    "island_labels",
    "energized_nodes",
    "to_pandapower",
    "run_power_flow",
    "solve_pandapower",
    "norton_currents",
    "shared_power_flow",
    "dg_loading",
]
