"""sdfc_sim/README.md lists every node parameter sim_node declares (the plant.* and fault.* families
by their prefixes), and sim.yaml gives every one of them a value."""
import pathlib

from sdfc_sim.sim_node import NODE_PARAMETERS, node_defaults

PKG = pathlib.Path(__file__).resolve().parents[1]


def test_readme_lists_every_node_parameter():
    readme = (PKG / "README.md").read_text()
    missing = [n for n in NODE_PARAMETERS if not n.startswith("fault.") and f"`{n}`" not in readme]
    assert not missing, f"sdfc_sim/README.md does not document {missing}"
    assert "`fault.*`" in readme and "`plant.*`" in readme and "`hold_at_tick`" in readme


def test_sim_yaml_has_every_node_parameter():
    defaults = node_defaults()
    assert set(NODE_PARAMETERS) <= set(defaults)
