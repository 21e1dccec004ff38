# Accuracy gates (rmc/gates.py, docs/ci.md): all off (null). When one is set and fails, every
# output is still written, the last line names the gate with its value and limit, and the exit
# status is 3. A gate whose figure the run does not have (a truth gate on real data) fails as
# "not available".
heldout_position_mm: null      # held-out relative RMS vs the measurements, after [mm]
heldout_orientation_deg: null  # the same, orientation [deg]
truth_position_mm: null        # held-out relative RMS vs the true robot (simulations) [mm]
truth_orientation_deg: null    # the same, orientation [deg]
floor_ratio: null              # held-out position RMS / noise floor (simulations)
max_rejected_share: null       # rejected views / all views, 0..1
rank: null                     # expected rank of the identification Jacobian (equality)
normalised_rms: null           # identified vs injected errors in their own sigma, RMS
                               # (simulations; 1 when sigma is honest)
junit: null                    # FILE: the verdicts as JUnit XML (a testcase per gate)
