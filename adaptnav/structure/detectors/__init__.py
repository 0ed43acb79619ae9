"""The tests of fault detection, each a pure step function on an immutable state.

Every state is a tuple of plain numbers (JSON-able as it is, cheap to keep for going back in time);
``step`` returns the new state and what the test saw. Each test watches one stream of normalised
innovations (one value per axis) or of raw values:

* :mod:`.scale`: the level of a stream's squared innovations, followed slowly (what is normal for it);
* :mod:`.cusum`: Page's two-sided CUSUM for a mean shift, with the onset estimate;
* :mod:`.window`: the sliding-window NIS for a noise burst (jamming);
* :mod:`.stuck`: a run of identical values;
* :mod:`.timing`: a sample time off its sensor's grid (a clock jump).
"""
