"""The simulated arm (issue 3): BLDC motor + power stage, friction, Hall and current sensors,
and the MuJoCo arm that ties them together (:class:`ArmPlant`). ROS-free."""
from sdfc.plant.arm import ArmPlant, GroundTruth, Obstacle, SensorFrame
from sdfc.plant.params import (CurrentSensorParams, FrictionParams, HallParams, JointParams, MotorTypeParams,
                               PlantParams)

__all__ = ["ArmPlant", "GroundTruth", "Obstacle", "SensorFrame", "PlantParams", "JointParams", "MotorTypeParams",
           "FrictionParams", "HallParams", "CurrentSensorParams"]
