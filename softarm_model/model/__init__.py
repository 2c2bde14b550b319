"""Pure model core: parameters, stiffness laws, effects and the solver (no ROS)."""
from softarm_model.model.effects import Effect, EFFECTS
from softarm_model.model.params import (ArmParams, from_ros_parameters, load_params,
                                        MODEL_PARAMETER_NAMES, PAPER_AE, PAPER_EI,
                                        read_ros_parameters, save_params, StiffnessLaw,
                                        to_ros_parameters)
from softarm_model.model.solver import solve, SolveResult, Status

__all__ = ['ArmParams', 'EFFECTS', 'Effect', 'from_ros_parameters', 'load_params',
           'MODEL_PARAMETER_NAMES', 'PAPER_AE', 'PAPER_EI', 'read_ros_parameters',
           'save_params', 'SolveResult', 'solve', 'Status', 'StiffnessLaw',
           'to_ros_parameters']
