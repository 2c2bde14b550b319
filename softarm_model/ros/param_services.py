"""
The node's six parameter services, with ``set_parameters`` applied whole or not at all.

rclpy's own services set a request's parameters one by one, so ``ros2 param load`` of a
file that is wrong in part leaves the node in a mixed state. ``ShapeNode`` starts without
them (``start_parameter_services=False``) and serves these instead, under the standard
names and types, through the node's public parameter API: ``set_parameters`` checks the
whole request as one change (an unknown name refuses it, naming the name) and answers
each parameter with the one verdict. The other five behave as the standard ones.
"""
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically)
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameters
from softarm_model.model.params import is_spatial_key


class ParameterServices:
    """Serve describe, get, get_types, list, set (whole or nothing) and set_atomically."""

    def __init__(self, node, guard):
        """Create the services of ``node``; ``guard.wrap`` guards each handler."""
        self._node = node
        name = node.get_name()
        for kind, suffix, handler in (
                (DescribeParameters, 'describe_parameters', self._describe),
                (GetParameters, 'get_parameters', self._get),
                (GetParameterTypes, 'get_parameter_types', self._types),
                (ListParameters, 'list_parameters', self._list),
                (SetParameters, 'set_parameters', self._set),
                (SetParametersAtomically, 'set_parameters_atomically', self._set_atomically)):
            node.create_service(kind, f'{name}/{suffix}',
                                guard.wrap(f'the {suffix} service', handler,
                                           lambda err, request, response: response),
                                qos_profile=qos_profile_parameters)

    def _known(self, names):
        return all(self._node.has_parameter(n) for n in names)

    def _describe(self, request, response):
        if self._known(request.names):
            response.descriptors = self._node.describe_parameters(list(request.names))
        return response

    def _get(self, request, response):
        if self._known(request.names):
            response.values = [self._node.get_parameter(n).get_parameter_value()
                               for n in request.names]
        return response

    def _types(self, request, response):
        if self._known(request.names):
            response.types = [int(t) for t in
                              self._node.get_parameter_types(list(request.names))]
        return response

    def _list(self, request, response):
        response.result = self._node.list_parameters(list(request.prefixes), request.depth)
        return response

    def _set(self, request, response):
        result = self._apply(request.parameters)
        response.results = [SetParametersResult(successful=result.successful,
                                                reason=result.reason)
                            for _ in request.parameters]
        return response

    def _set_atomically(self, request, response):
        response.result = self._apply(request.parameters)
        return response

    def _apply(self, messages):
        """Set parameter messages as one change; return the one SetParametersResult."""
        parameters = [Parameter.from_parameter_msg(m) for m in messages]
        # Unsetting what is not set changes nothing (an unset 3-D key stays unset).
        parameters = [p for p in parameters if self._node.has_parameter(p.name) or
                      p.type_ != Parameter.Type.NOT_SET]
        unknown = [p.name for p in parameters if not self._node.has_parameter(p.name)]
        if unknown:
            spatial = [n for n in unknown if is_spatial_key(n)]
            why = (f'3-D keys ({", ".join(spatial)}) are read at startup only: restart the '
                   f'node with them' if spatial else
                   'not parameters of this node (shape_node --help lists them)')
            return SetParametersResult(
                successful=False,
                reason=f'unknown parameter(s) {", ".join(unknown)}: {why}; nothing applied')
        if not parameters:
            return SetParametersResult(successful=True)
        try:
            result = self._node.set_parameters_atomically(parameters)
        except ParameterException as err:
            result = SetParametersResult(successful=False, reason=str(err))
        if not result.successful and len(parameters) > 1:
            result.reason += ' (the request is applied whole or not at all: nothing applied)'
        return result
