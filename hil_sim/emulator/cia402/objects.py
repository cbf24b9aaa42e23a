"""The emulated drive's object dictionary: the EDS for the shape, a dict for the values.

:class:`ObjectStore` reads the project's EDS with canopen
(:func:`canopen.import_od`, ``$NODEID`` resolved) for every object's data type,
access and limits, and keeps the values itself. Reads and writes by SDO
(:mod:`~hil_sim.emulator.cia402.sdo_server`) go through :meth:`ObjectStore.read`
and :meth:`ObjectStore.write`, which enforce CiA 301's rules and answer with
its abort codes (:class:`SdoAbort`); the drive checks what the rules of its
objects add (a PDO mapping changed while the PDO is valid, a mode not
supported) in a ``validate`` hook, and objects whose value is the drive's
state (statusword, position actual...) are ``live``: read from the drive, not
stored; ``on_write`` tells the drive what was written.
:meth:`ObjectStore.snapshot` / :meth:`ObjectStore.restore` keep the values a
reboot comes back with (0x1010 stores them).
"""

from __future__ import annotations

from collections.abc import Callable

from canopen import import_od
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes
from canopen.sdo.constants import (
    ABORT_LENGTH_TOO_HIGH,
    ABORT_LENGTH_TOO_LOW,
    ABORT_NO_SUBINDEX,
    ABORT_NOT_IN_OD,
    ABORT_READ_WRITEONLY,
    ABORT_VALUE_TOO_HIGH,
    ABORT_VALUE_TOO_LOW,
    ABORT_WRITE_READONLY,
)

from hil_sim.errors import SimError

Value = int | str | bytes
Key = tuple[int, int]
#: A drive's check of a write: the abort code, or ``None`` to accept it.
Validator = Callable[[int, int, Value], int | None]
#: Called after a write by SDO was stored: the drive acts on it (a new heartbeat period...).
WriteHook = Callable[[int, int], None]


def as_value(decoded: object) -> Value:
    """A value canopen decoded, as the store keeps it (a REAL would be kept as an integer: none is used)."""
    if isinstance(decoded, (int, str, bytes)):
        return decoded
    if isinstance(decoded, bytearray):
        return bytes(decoded)
    return int(decoded) if isinstance(decoded, float) else 0


class SdoAbort(SimError):
    """An SDO access refused with a CiA 301 abort code."""

    def __init__(self, code: int, what: str = "") -> None:
        super().__init__(f"SDO abort 0x{code:08X}{': ' + what if what else ''}")
        self.code = code


def _variables(od: object) -> dict[Key, ODVariable]:
    out: dict[Key, ODVariable] = {}
    for index in od:  # type: ignore[attr-defined]
        obj = od[index]  # type: ignore[index]
        if isinstance(obj, ODVariable):
            out[(index, 0)] = obj
        elif isinstance(obj, (ODRecord, ODArray)):
            for sub in obj:
                out[(index, int(sub))] = obj[sub]
    return out


class ObjectStore:
    """The values of one drive's objects (see the module docstring).

    Parameters
    ----------
    eds_path, node_id
        The EDS and the node id its ``$NODEID`` stands for.
    """

    def __init__(self, eds_path: str, node_id: int) -> None:
        self.od = import_od(eds_path, node_id)
        self.vars = _variables(self.od)
        self.indices = {k[0] for k in self.vars}
        #: The objects' indices in order (the PDO parameters are looked up among them).
        self.sorted_indices = tuple(sorted(self.indices))
        self._values: dict[Key, Value] = {k: self._default(v) for k, v in self.vars.items()}
        self._saved = dict(self._values)
        self.live: dict[Key, Callable[[], int]] = {}
        self.validate: Validator | None = None
        self.on_write: WriteHook | None = None

    @staticmethod
    def _default(var: ODVariable) -> Value:
        d = var.value if var.value is not None else var.default
        if d is None:
            return "" if var.data_type == datatypes.VISIBLE_STRING else 0
        return d if isinstance(d, (int, str, bytes)) else int(d)

    # ------------------------------------------------------------------ the drive's own access
    def get(self, index: int, sub: int = 0) -> int:
        """An integer object's value (live objects read from the drive)."""
        getter = self.live.get((index, sub))
        if getter is not None:
            return getter()
        v = self._values[(index, sub)]
        return v if isinstance(v, int) else 0

    def set(self, index: int, sub: int, value: Value) -> None:
        """Set a value without any check (the drive's own bookkeeping)."""
        self._values[(index, sub)] = value

    def snapshot(self) -> None:
        """Keep the current values as the ones a reboot restores (0x1010 "save")."""
        self._saved = dict(self._values)

    def restore(self) -> None:
        """The values kept by :meth:`snapshot` (the EDS defaults if never saved): what a reboot loads."""
        self._values = dict(self._saved)

    # ------------------------------------------------------------------ SDO access
    def variable(self, index: int, sub: int) -> ODVariable:
        """The object's description.

        Raises
        ------
        SdoAbort
            No such object (0x06020000) or sub-index (0x06090011).
        """
        var = self.vars.get((index, sub))
        if var is None:
            raise SdoAbort(ABORT_NO_SUBINDEX if index in self.indices else ABORT_NOT_IN_OD)
        return var

    def read(self, index: int, sub: int) -> bytes:
        """The object's value, encoded as on the wire.

        Raises
        ------
        SdoAbort
            Not in the dictionary, or write-only (0x06010001).
        """
        var = self.variable(index, sub)
        if not var.readable:
            raise SdoAbort(ABORT_READ_WRITEONLY)
        getter = self.live.get((index, sub))
        value: Value = getter() if getter is not None else self._values[(index, sub)]
        return bytes(var.encode_raw(value))

    def write(self, index: int, sub: int, data: bytes) -> None:
        """Write the object from its wire encoding.

        Raises
        ------
        SdoAbort
            Not in the dictionary, read-only (0x06010002), wrong length
            (0x06070012 / 0x06070013), beyond its limits (0x06090031 /
            0x06090032), or refused by the drive's ``validate``.
        """
        var = self.variable(index, sub)
        if not var.writable:
            raise SdoAbort(ABORT_WRITE_READONLY)
        if var.fixed_size:
            size = len(var) // 8
            if len(data) != size:
                raise SdoAbort(ABORT_LENGTH_TOO_HIGH if len(data) > size else ABORT_LENGTH_TOO_LOW)
        value = as_value(var.decode_raw(data))
        if isinstance(value, int):
            if var.max is not None and value > var.max:
                raise SdoAbort(ABORT_VALUE_TOO_HIGH)
            if var.min is not None and value < var.min:
                raise SdoAbort(ABORT_VALUE_TOO_LOW)
        if self.validate is not None:
            code = self.validate(index, sub, value)
            if code is not None:
                raise SdoAbort(code)
        self._values[(index, sub)] = value
        if self.on_write is not None:
            self.on_write(index, sub)
