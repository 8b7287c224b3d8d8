"""Fully populated messages: a distinct, non-default value in every field, nested ones too."""

import array
import importlib

import numpy as np
from rosidl_parser import definition


def message_class(type_name):
    """The generated class of a type name such as 'hexabio_msgs/msg/Fault'."""
    package, interface, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{interface}'), name)


def sample(cls, seed=1):
    """An instance of the message class cls with every field set to a non-default value."""
    message = cls()
    fields = zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)
    for index, (field, slot) in enumerate(fields):
        setattr(message, field, _value(slot, seed + 10 * index))
    return message


def _value(slot, seed):
    if isinstance(slot, definition.NamespacedType):
        return sample(message_class('/'.join([*slot.namespaces, slot.name])), seed)
    if isinstance(slot, definition.Array):
        return [_value(slot.value_type, seed + i) for i in range(slot.size)]
    if isinstance(slot, definition.AbstractSequence):
        size = min(3, getattr(slot, 'maximum_size', 3))
        return [_value(slot.value_type, seed + i) for i in range(size)]
    if isinstance(slot, definition.AbstractGenericString):
        return f'sample {seed}'[:getattr(slot, 'maximum_size', None)]
    return _basic_value(slot.typename, seed)


def _basic_value(typename, seed):
    if typename == 'boolean':
        return True
    if typename in definition.FLOATING_POINT_TYPES:
        return seed + 0.5
    if typename == 'octet':
        return bytes([seed % 256])
    if typename == 'char':
        return chr(ord('a') + seed % 26)
    bits = int(typename.removeprefix('u').removeprefix('int'))
    if typename.startswith('u'):  # near the top of the range, to catch narrowing
        return 2 ** bits - 1 - seed % 100
    return -(2 ** (bits - 1)) + seed % 100  # negative, near the bottom of the range


def to_plain(value):
    """A message as nested dicts and lists of Python scalars, for comparisons."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {field: to_plain(getattr(value, field))
                for field in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple, np.ndarray, array.array)):
        return [to_plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
