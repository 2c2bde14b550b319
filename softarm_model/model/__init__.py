"""Pure model core: parameters, stiffness laws, effects and the solver (no ROS)."""
from softarm_model.model.arm import Body, check_tendon_names, Marker, Tendon
from softarm_model.model.effects import Effect, EFFECTS
from softarm_model.model.params import (ArmParams, from_ros_parameters, load_params,
                                        MODEL_PARAMETER_NAMES, PAPER_AE, PAPER_EI,
                                        read_ros_parameters, save_params, StiffnessLaw,
                                        to_ros_parameters)
from softarm_model.model.solver import solve, SolveResult, Status

__all__ = ['ArmParams', 'Body', 'check_tendon_names', 'EFFECTS', 'Effect',
           'from_ros_parameters', 'load_params', 'Marker', 'MODEL_PARAMETER_NAMES', 'PAPER_AE',
           'PAPER_EI', 'read_ros_parameters', 'save_params', 'SolveResult', 'solve', 'Status',
           'StiffnessLaw', 'Tendon', 'to_ros_parameters']
