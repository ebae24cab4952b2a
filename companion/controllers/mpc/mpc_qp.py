"""The MPC QP with the controller's per-tick fast path: the reference preview given as linear pieces.

:class:`MpcQp` is :class:`~companion.controllers.mpc.mpc_qp_core.MpcQpCore` (the condensed QP, its buffers and the
stack / preview updates; the formulation is in that module's docstring) plus :meth:`MpcQp.update_from_pieces`,
which composes the QP's parameter map with the trajectory's preview tables (:mod:`companion.controllers.mpc.mpc_maps`)
so that one small product a tick writes the velocity rows, f and the reference yaw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from companion.controllers.mpc.mpc_maps import JunctionMap, SegmentMap, junction_map, segment_map
from companion.controllers.mpc.mpc_qp_core import PIECE_SLOTS, MpcPlan, MpcQpCore
from companion.controllers.qp_solvers import QpResult
from companion.references import PreviewPiece


class MpcQp(MpcQpCore):
    """The condensed MPC QP (see :class:`MpcQpCore` for the arguments) with the pieces fast path."""

    def update_from_pieces(
        self,
        pieces: Sequence[PreviewPiece],
        u_prev: Sequence[float] | np.ndarray,
        *,
        push: bool = True,
        x0_disturbance: Sequence[float] | None = None,
    ) -> None:
        """:meth:`update_from_preview` for a preview given as linear pieces, rows 0..N.

        With stack = Σ table @ coords (:func:`companion.references.preview_pieces` on a
        grid built on :attr:`coords_buffer`), the velocity rows of the upper bounds, f and the
        reference yaw are one product of a cached map with [coords, x0, w, 1, u_prev]
        (:mod:`companion.controllers.mpc.mpc_maps`); across a junction one small correction
        more. The stack buffer is filled when something asks for it (:meth:`reference_stack`).
        ``x0_disturbance`` (nx + 3 floats), if given, is written into :attr:`x0_disturbance`
        together with u_prev (one write instead of two).
        """
        last = pieces[-1]
        segment = self._segments.get(id(last.full))  # a map keeps its table alive: ids stay unique
        if segment is None and len(pieces) <= 2:
            segment = self._new_segment(last)
        junction = None
        if len(pieces) == 2:  # across a junction: the first rows are the first segment's
            first = pieces[0]
            junction = self._junctions.get((id(first.full), id(last.full)))  # it keeps both alive
            if junction is None:
                junction = self._new_junction(first, last)
        if segment is None or (junction is None and len(pieces) != 1):  # no map: through the stack
            for p in pieces:
                np.dot(p.table, p.coords, out=self._stack_flat[12 * p.a : 12 * p.b])
            if x0_disturbance is not None:
                self.x0_disturbance[:] = x0_disturbance
            self.update_from_preview(u_prev, push=push)
            return
        if last.coords is not segment.source:  # not written in place (another grid)
            segment.coords[:] = last.coords
        self._clip_previous(u_prev, x0_disturbance)
        segment.product()
        if junction is not None:
            if first.coords is not junction.source:
                junction.first_coords[:] = first.coords
            np.dot(junction.maps[first.b], junction.coords, out=self._corr)
            np.add(self._f_yaw, self._corr, out=self._f_yaw)
            self._pieces = ((first, junction.first_coords), (last, segment.coords))
        else:
            self._pieces = ((last, segment.coords),)
        self._stale_x = self._stale_u = self._stale_stack = True
        if push:
            self.push()

    def _new_segment(self, piece: PreviewPiece) -> SegmentMap | None:
        nv, nU = 6 * self.N if self.soft else 0, self.N * self.nu
        params = self._param[: PIECE_SLOTS + self._nb]
        segment = segment_map(piece, self._k_stack, self._base, params, slice(nv, nv + nU), self._out)
        if segment is not None:
            if len(self._segments) >= 64:
                self._segments.clear()
            self._segments[id(piece.full)] = segment
        return segment

    def _new_junction(self, first: PreviewPiece, second: PreviewPiece) -> JunctionMap | None:
        if first.b != second.a or first.a != 0 or second.b != self.N + 1:
            return None
        junction = junction_map(first, second, self._k_stack, self.coords_buffer, self.n)
        if junction is None:
            return None
        if len(self._junctions) >= 64:
            self._junctions.clear()
        self._junctions[(id(first.full), id(second.full))] = junction
        return junction

    def reference_stack(self) -> np.ndarray:
        """The reference stack (N + 1, 3, 4) of the last update (:attr:`stack_buffer`)."""
        self._refresh()
        return self.stack_buffer

    def full_cost(self, plan: MpcPlan) -> float:
        """The plan's cost including the terms the QP drops (constant in U), for logs and tests."""
        self._refresh()
        E = self._e.reshape(self.N, self.nx)
        up = self._up
        return (
            plan.cost
            + float(np.sum((E[:-1] @ self._Q) * E[:-1]))
            + float(E[-1] @ self.terminal_weight @ E[-1])
            + float(np.sum(0.5 * self._two_r * self._u_ref * self._u_ref))
            + float(np.sum(0.5 * self._two_s * up * up))
        )

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Predicted states x_1..x_N, (N, nx), for an input sequence under the last update.

        After the fast paths the free response is computed here, from the current :attr:`x0`
        and :attr:`disturbance`.
        """
        self._refresh()
        states: np.ndarray = (self._xfree + self._Gamma @ inputs.reshape(-1)).reshape(self.N, self.nx)
        return states



class PlannedFromResult:
    """``last_plan`` of a controller that keeps its QP's last good result and builds the plan only when asked.

    The MPC and tube-MPC controllers store ``(_result, _plan = None)`` after a good solve (making the plan every
    tick costs more than the tick's other bookkeeping) and read the plan back here, for logs and for their
    shifted-plan fallback (:meth:`_shifted_plan_input`).
    """

    qp: MpcQp
    _plan: MpcPlan | None
    _result: QpResult | None
    _plan_time_s: float

    @property
    def last_plan(self) -> MpcPlan | None:
        """The last successful plan (made from the solver's result when asked for)."""
        if self._plan is None and self._result is not None:
            self._plan = self.qp.plan_from(self._result)
        return self._plan

    def _shifted_plan_input(
        self, time_s: float, dt_s: float, horizon_steps: int, max_shift_steps: int
    ) -> np.ndarray | None:
        """The last plan's input for ``time_s`` (k = 1 .. min(N - 1, max shift) steps on), else None."""
        plan = self.last_plan
        if plan is None:
            return None
        k = round((time_s - self._plan_time_s) / dt_s)
        return plan.inputs[k] if 1 <= k <= min(horizon_steps - 1, max_shift_steps) else None


__all__ = ["MpcPlan", "MpcQp", "PlannedFromResult"]
