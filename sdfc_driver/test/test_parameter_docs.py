"""The README's parameter tables follow the schemas (generated, never hand-copied)."""
import pathlib
import re

import pytest

from sdfc.firmware.config import schema_markdown

PKG = pathlib.Path(__file__).resolve().parents[1]


def test_readme_firmware_table_is_the_generated_one():
    readme = (PKG / "README.md").read_text()
    m = re.search(r"<!-- firmware-parameters:begin -->\n(.*)<!-- firmware-parameters:end -->", readme, re.S)
    assert m, "README lost its firmware-parameters markers"
    assert m.group(1) == schema_markdown(), "regenerate the table with sdfc.firmware.config.schema_markdown()"


@pytest.mark.ros
def test_readme_lists_every_node_parameter():
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter

    from sdfc_driver.driver_node import DriverNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = DriverNode(node_name="docs_probe", context=ctx, parameter_overrides=[Parameter("joint", value="J1")])
        names = [n for n in node.list_parameters([], 0).names if not n.startswith("J1.") and n not in ("use_sim_time", "start_type_description_service")]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    readme = (PKG / "README.md").read_text()
    assert names and all(f"`{n}`" in readme for n in names), [n for n in names if f"`{n}`" not in readme]
