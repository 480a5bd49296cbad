"""A sampled measurement channel's update (``blocks.pose_sensor``'s ``SampledPoseChannel``),
compiled: deliver the due buffered samples, then take the sample of the update's time. One call
per update for one vehicle or a stack, a loop over the running vehicles inside it.

The channel's timing, draws and configuration are ``auv_drake.model.sensor_channel``'s
``ChannelModel``; the block computes the sample index and its draws (pure functions of seed,
stream and index) and hands them in with the state groups. The kernel is compiled by numba on
first use and cached on disk.
"""

from auv_drake.model.ekf_kernels import compile_kernel

#: Columns of the bookkeeping group: [number of pending samples, index of the next sample].
NUM_PENDING, NEXT_SAMPLE = range(2)


@compile_kernel
def advance_channels(vehicles, t, period, latency, tolerance, sample, sample_due, pose,
                     components, dropped, error, measurement, time, count, pending, bookkeeping):
    """The update at t of the channels of ``vehicles`` (indices into the stacks' leading axis),
    in place on their state groups (the others' are left as they are): ``measurement`` (N, m),
    ``time`` (N,), ``count`` (N,), ``pending`` (N, capacity, 1 + m) rows [k, value] oldest
    first, ``bookkeeping`` (N, 2) [number pending, next sample]. Per vehicle:

    1. the pending samples due at t (k T + latency <= t + ``tolerance``: the leading rows) are
       delivered, oldest first: the newest of them is the measurement, taken at k T; the count
       grows by their number and the buffer shifts up, zeros filling its end;
    2. at a sample time (``sample`` = k >= 0; -1 otherwise) sample k is taken unless it has been
       (next sample > k): ``pose[components] + error`` (vehicle's ``error`` (m,) of sample k),
       unless ``dropped``; delivered at once if ``sample_due``, else buffered.

    ``pose`` (N, 3), ``components`` (m,) indices into it. Returns the first vehicle whose buffer
    was full when a sample was to be buffered (its groups part-written) or whose number pending
    is outside [0, capacity] (its groups unread), or -1."""
    capacity, width = pending.shape[1], pending.shape[2]
    m = components.shape[0]
    for vehicle in vehicles:
        buffer = pending[vehicle]
        if not 0.0 <= bookkeeping[vehicle, NUM_PENDING] <= capacity:
            return vehicle
        num_pending = int(bookkeeping[vehicle, NUM_PENDING])
        next_sample = int(bookkeeping[vehicle, NEXT_SAMPLE])
        num_due = 0
        while num_due < num_pending and buffer[num_due, 0] * period + latency <= t + tolerance:
            num_due += 1
        if num_due > 0:
            for a in range(m):
                measurement[vehicle, a] = buffer[num_due - 1, 1 + a]
            time[vehicle] = buffer[num_due - 1, 0] * period
            for row in range(capacity):
                for column in range(width):
                    buffer[row, column] = (buffer[row + num_due, column]
                                           if row + num_due < capacity else 0.0)
            num_pending -= num_due
            count[vehicle] = count[vehicle] + num_due
        if sample >= 0 and next_sample <= sample:
            next_sample = sample + 1
            if not dropped[vehicle]:
                if sample_due:
                    for a in range(m):
                        measurement[vehicle, a] = pose[vehicle, components[a]] + error[vehicle, a]
                    time[vehicle] = sample * period
                    count[vehicle] = count[vehicle] + 1
                else:
                    if num_pending >= capacity:
                        return vehicle
                    buffer[num_pending, 0] = sample
                    for a in range(m):
                        value = pose[vehicle, components[a]] + error[vehicle, a]
                        buffer[num_pending, 1 + a] = value
                    num_pending += 1
        bookkeeping[vehicle, NUM_PENDING] = num_pending
        bookkeeping[vehicle, NEXT_SAMPLE] = next_sample
    return -1
