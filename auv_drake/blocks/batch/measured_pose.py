"""The held measured pose [x, y, psi] of N vehicles (``add_measured_pose``, N-wide)."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.pose_sensor import HEADING_COMPONENTS, POSITION_COMPONENTS


class BatchMeasuredPose(LeafSystem):
    """Each vehicle's latest delivered position and heading measurements interleaved into its
    [x, y, psi] (m, m, rad): what ``add_measured_pose``'s ``Multiplexer([2, 1])`` gives one
    vehicle; a disabled channel's components are the exact pose's (its ``Demultiplexer``).

    Input ports (only those needed): position_measurement (2 N) if ``position``,
    heading_measurement (N) if ``heading``, pose (3 N; the plant's) if either is disabled.
    Output port: measured_pose (3 N), feedthrough from the inputs. No state.
    """

    def __init__(self, batch_size: int, position: bool, heading: bool):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        if not (position or heading):
            raise ValueError("BatchMeasuredPose: no channel enabled (the measured pose is then "
                             "the plant's pose itself)")
        self._parts = []  # (input port, components it fills)
        if not (position and heading):
            self._parts.append((self.DeclareVectorInputPort("pose", 3 * N), [0, 1, 2]))
        if position:
            self._parts.append((self.DeclareVectorInputPort(
                "position_measurement", len(POSITION_COMPONENTS) * N), list(POSITION_COMPONENTS)))
        if heading:
            self._parts.append((self.DeclareVectorInputPort(
                "heading_measurement", len(HEADING_COMPONENTS) * N), list(HEADING_COMPONENTS)))
        self.measured_pose_output_port = self.DeclareVectorOutputPort(
            "measured_pose", 3 * N, self._calc_measured_pose,
            prerequisites_of_calc={port.ticket() for port, _ in self._parts})

    def _calc_measured_pose(self, context, output):
        pose = np.empty((self.batch_size, 3))
        for port, components in self._parts:  # the exact pose first, then the channels
            pose[:, components] = batch_rows(port.Eval(context), self.batch_size)
        output.SetFromVector(pose.ravel())
