"""A parameter table (hexabio_core.params) on a node, declared with descriptors.

Each change is validated before it is taken and applied after.

Only node code imports this module (it uses rclpy); the tables themselves are pure.
"""
from __future__ import annotations

from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from hexabio_core.nodes.common import declare, one_line, parameter_value
from hexabio_core.params import build, check, FLOAT, INT, STRS, Table


def table_values(node: Node, table: Table) -> dict[str, Any]:
    """{name: value} of the table's parameters as the node holds them now."""
    return {p.name: parameter_value(node, p.name) for p in table}


def declare_table(node: Node, table: Table, cls=None, *,
                  apply: Callable[[Any], None] | None = None, base: Any = None) -> Any:
    """Declare every parameter of ``table`` on ``node``.

    Each ParameterDescriptor carries the description with its unit, read_only, a number's
    range (FloatingPointRange or IntegerRange: rclpy refuses a value outside it, from the
    command line or a set) and, in ``additional_constraints``, the range, length and
    choices in words (a list's are checked here: rclpy checks no array).

    When the table has settable parameters (``read_only`` False), an on-set-parameters
    callback checks every change of them against the table and builds ``cls`` from the
    values the change leaves (so the object's own rules hold too, e.g. one field against
    another); a refusal's reason names the parameter. An accepted change is applied after
    it is set (a post-set-parameters callback): ``apply`` gets the new object.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    table : tuple of hexabio_core.params.Param
        Its parameters.
    cls : type, optional
        The parameter object the table builds (hexabio_core.params.build); None: the
        values are returned as they are.
    apply : callable, optional
        Called with the new object (or values) after an accepted change; required when
        the table has settable parameters.
    base : cls, optional
        The object whose fields outside the table the built objects keep (default: the
        class's defaults).

    Returns
    -------
    cls or dict
        The parameter object of the declared values, or {name: value} without ``cls``.

    Raises
    ------
    ValueError
        Naming the parameter: a value (a command line's, a params file's) that is not
        one of the table's, or that ``cls`` refuses.
    """
    values = {}
    for p in table:
        words = p.constraints()
        # an empty list's type is declared (rclpy would take [] for a byte array)
        default = p.default if p.default != [] else \
            Parameter.Type.STRING_ARRAY if p.kind == STRS else Parameter.Type.DOUBLE_ARRAY
        declare(node, p.name, default, p.text(), settable=not p.read_only,
                bounds=p.range if p.kind in (INT, FLOAT) else None,
                **({'additional_constraints': words} if words else {}))
        values[p.name] = check(p, parameter_value(node, p.name))

    def make(given: dict[str, Any]) -> Any:
        return build(cls, table, given, base) if cls is not None else \
            {p.name: check(p, given[p.name]) for p in table}

    result = make(values)
    settable = {p.name for p in table if not p.read_only}
    if not settable:
        return result
    if apply is None:
        raise TypeError('declare_table: a table with settable parameters needs apply')

    def on_set(parameters) -> SetParametersResult:
        changes = {q.name: q.value for q in parameters if q.name in settable}
        if changes:
            try:
                make({**table_values(node, table), **changes})
            except (TypeError, ValueError) as err:
                return SetParametersResult(successful=False, reason=one_line(err))
        return SetParametersResult(successful=True)

    def post_set(parameters) -> None:
        if any(q.name in settable for q in parameters):
            apply(make(table_values(node, table)))

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    return result
