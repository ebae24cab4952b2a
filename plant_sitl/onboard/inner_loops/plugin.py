"""What an onboard inner loop declares to be selectable by SIM_INNER_LOOP (see :mod:`.registry`).

An inner loop is one module: a kernel law in C (``onboard/csrc``, the PX4 1 kHz cascade, CFO-MCC) or a Python
:class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` the kernel calls at the loop's own rate. Its module
declares one :class:`InnerLoopPlugin`: the SIM_INNER_LOOP value and label, its parameter group (a
:class:`~plant_sitl.parameters.group.ParamGroup`, whose specs join the vehicle's table), its rate, its input and
output, and how the vehicle hands it the group and selects it. The vehicle pushes every loop's group into the
plant at start-up and on each PARAM_SET of one of its parameters, and selects the one SIM_INNER_LOOP names.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from plant_sitl.parameters.group import ParamGroup
from plant_sitl.physics.kernel_types import ExternalInnerLoop, InnerLoop


class Plant(Protocol):
    """What selecting a loop needs of :class:`plant_sitl.physics.kernel.Quadrotor`.

    The kernel wrapper imports the C loops' modules, so this module names it by its methods only.
    """

    def set_inner_loop(self, loop: InnerLoop) -> None:
        """Select a kernel law."""
        ...

    def set_external_loop(self, loop: ExternalInnerLoop | None) -> None:
        """Select a plug-in loop outside the kernel, or none."""
        ...


Configure = Callable[[Any, Any], None]
"""Push a loop's parameter group into the plant (a Quadrotor; in flight too)."""


@dataclass(frozen=True, slots=True)
class InnerLoopPlugin:
    """One selectable inner loop."""

    value: int
    """Its SIM_INNER_LOOP value."""
    label: str
    """The SIM_INNER_LOOP enumeration label served over MAVLink."""
    group: type[ParamGroup]
    """Its parameter group."""
    language: str
    """"C" (a kernel law, runs inside kernel_advance) or "Python" (an ExternalInnerLoop)."""
    rate: str
    """When it runs."""
    input: str
    """What it tracks."""
    output: str
    """What it commands: "torques + collective" (through the airframe's mixer) or "motor commands"."""
    configure: Configure
    """Hand the plant the loop's group (called for every loop, selected or not)."""
    kernel_law: InnerLoop | None = None
    """C loops: the kernel law to select."""
    make: Callable[[Any, Any], ExternalInnerLoop] | None = None
    """Python loops: build the ExternalInnerLoop for the plant's airframe and the group."""

    def select(self, plant: Plant, group: ParamGroup) -> None:
        """Fly attitude setpoints with this loop from the next step on (body rates keep the PX4 rate loop)."""
        if self.kernel_law is not None:
            plant.set_external_loop(None)
            plant.set_inner_loop(self.kernel_law)
        elif self.make is not None:
            plant.set_inner_loop(InnerLoop.PX4)
            plant.set_external_loop(self.make(plant, group))
        else:
            raise ValueError(f"inner loop {self.value} ({self.label}) has neither a kernel law nor a factory")


__all__ = ["Configure", "InnerLoopPlugin", "Plant"]
