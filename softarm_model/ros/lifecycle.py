"""
``shape_node --lifecycle``: the shape node as a managed (lifecycle) node.

The same work as ``ShapeNode`` (``node.ShapeServer``), in the standard transitions:
configure reads and checks the parameters, builds the model, creates the interfaces and
warms the solver up (a bad configuration fails the transition, with the reason logged);
activate starts answering; deactivate stops answering (inputs are counted as ``inactive``,
diagnostics go on); cleanup and shutdown destroy what configure made and undeclare its
parameters, so that a new configure reads them afresh.
"""
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from softarm_model.names import NODE_NAME
from softarm_model.ros.gate import Throttle
from softarm_model.ros.guard import CallbackGuard
from softarm_model.ros.node import LOG_THROTTLE_S, ShapeServer
from softarm_model.ros.param_services import ParameterServices

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
# The node's entity lists and how each kind is destroyed (rclpy.node.Node's public API).
_KINDS = {'publishers': 'destroy_publisher', 'subscriptions': 'destroy_subscription',
          'services': 'destroy_service', 'timers': 'destroy_timer',
          'guards': 'destroy_guard_condition', 'clients': 'destroy_client'}


class ShapeLifecycleNode(ShapeServer, LifecycleNode):
    """The shape node whose interfaces live from configure to cleanup, answering if active."""

    _active = False

    def __init__(self, **kwargs):
        """Start unconfigured; ``kwargs`` go to ``rclpy.lifecycle.LifecycleNode``."""
        own_services = not kwargs.get('start_parameter_services')
        super().__init__(NODE_NAME, **{'start_parameter_services': False, **kwargs})
        if own_services:            # in every state, as rclpy's own would be
            ParameterServices(self, CallbackGuard(Throttle(self.get_logger(), LOG_THROTTLE_S),
                                                  alive=self.context.ok))
        self._before = None         # what existed before configure: kept at cleanup

    def _snapshot(self):
        return ({kind: list(getattr(self, kind)) for kind in _KINDS},
                set(self.list_parameters([], 0).names))

    def _undo(self):
        """Destroy what configure made, remove its callbacks, undeclare its parameters."""
        entities, parameters = self._before
        online = getattr(self, '_online', None)
        if online is not None:          # the estimator thread of this configuration
            online.close()
        for kind, destroy in _KINDS.items():
            keep = entities[kind]
            for entity in [e for e in getattr(self, kind) if e not in keep]:
                getattr(self, destroy)(entity)
        for add, callback in zip(('pre_set', 'on_set', 'post_set'),
                                 getattr(self, '_parameter_callbacks', ())):
            getattr(self, f'remove_{add}_parameters_callback')(callback)
        self._parameter_callbacks = ()
        for name in set(self.list_parameters([], 0).names) - parameters:
            self.undeclare_parameter(name)
        self._before = None

    def on_configure(self, state):
        """Read and check the parameters, create the interfaces, warm the solver up."""
        self._before = self._snapshot()
        try:
            self._setup(own_parameter_services=False)
        except (ValueError, ParameterException) as err:
            self.get_logger().error(f'configure failed: invalid configuration: {err}')
            self._undo()
            return FAILURE
        self._warm.wait()
        return SUCCESS

    def on_activate(self, state):
        """Answer inputs from now on."""
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state):
        """Stop answering; inputs are counted as inactive, diagnostics go on."""
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Destroy what configure made; a new configure starts afresh."""
        self._active = False
        self._undo()
        return SUCCESS

    def on_shutdown(self, state):
        """Stop answering and destroy what configure made, if it ran."""
        self._active = False
        if self._before is not None:
            self._undo()
        return SUCCESS
