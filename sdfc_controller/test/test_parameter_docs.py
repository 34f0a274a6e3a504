"""config/controller.yaml and the README's parameter table follow the nodes' parameter schemas."""
import pathlib

import pytest
import yaml

pytest.importorskip("rclpy")

PKG = pathlib.Path(__file__).resolve().parents[1]


def schemas():
    from sdfc_controller import joint_state_node, kinematics_node, model_feedforward_node, trajectory_node
    from sdfc_controller.tools import player_node, recorder_node

    return {"trajectory_node": trajectory_node.PARAMETERS, "kinematics_node": kinematics_node.PARAMETERS,
            "joint_state_node": joint_state_node.PARAMETERS,
            "model_feedforward_node": model_feedforward_node.PARAMETERS,
            "bag_recorder": recorder_node.PARAMETERS, "bag_player": player_node.PARAMETERS}


def test_params_file_has_every_parameter_with_its_default():
    cfg = yaml.safe_load((PKG / "config" / "controller.yaml").read_text())
    for node, params in schemas().items():
        file_params = dict(cfg[node]["ros__parameters"])
        file_params.pop("use_sim_time")
        assert set(file_params) == {name for name, _, _ in params}, node
        for name, default, descriptor in params:
            assert file_params[name] == default, (node, name)
            assert descriptor.description, (node, name)


def test_readme_lists_every_parameter():
    readme = (PKG / "README.md").read_text()
    for node, params in schemas().items():
        for name, _, _ in params:
            assert f"`{name}`" in readme, (node, name)


@pytest.mark.ros
def test_bag_nodes_declare_exactly_their_schema(rig, tmp_path):
    """The bag tools' PARAMETERS are what the nodes declare (so the tables above are complete)."""
    from rclpy.parameter import Parameter

    from sdfc import bags
    from sdfc.runlog import RunLog
    from sdfc_controller.tools import player_node, recorder_node

    log = RunLog()
    log.append("sensor_frames", [0] + [1.0, 0.5] * 7)
    bags.write_runlog(tmp_path / "bag", log)
    for cls, schema, path in ((recorder_node.BagRecorderNode, recorder_node.PARAMETERS, tmp_path / "rec"),
                              (player_node.BagPlayerNode, player_node.PARAMETERS, tmp_path / "bag")):
        node = cls(context=rig.context, parameter_overrides=[Parameter("path", value=str(path))])
        declared = set(node.list_parameters([], 0).names) - {"use_sim_time", "start_type_description_service"}
        assert declared == {name for name, _, _ in schema}, cls.__name__
        if hasattr(node, "close"):
            node.close()
        node.destroy_node()
