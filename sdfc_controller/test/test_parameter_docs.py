"""config/controller.yaml and the README's parameter table follow the nodes' parameter schemas."""
import pathlib

import pytest
import yaml

pytest.importorskip("rclpy")

PKG = pathlib.Path(__file__).resolve().parents[1]


def schemas():
    from sdfc_controller import joint_state_node, kinematics_node, model_feedforward_node, trajectory_node

    return {"trajectory_node": trajectory_node.PARAMETERS, "kinematics_node": kinematics_node.PARAMETERS,
            "joint_state_node": joint_state_node.PARAMETERS,
            "model_feedforward_node": model_feedforward_node.PARAMETERS}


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
