# Simulator ground truth, for evaluation only: never read by observer, PINN or controller.
std_msgs/Header header
uint64 sample_index           # same k as the PlantMeasurement of this sample
float64 x1_c                  # true outlet steam temperature (noise-free), degC
float64 x2_c                  # true attemperator (after-spray) steam temperature, degC
float64 phi                   # true multiplicative loss of effectiveness, 0..1 (effective input (1-phi)u)
float64 leak_frac             # stuck-open leak, fraction of valve range flowing whatever is commanded
float64 u_eff_kg_s            # spray flow that actually entered the steam, kg/s
float64 x1_ref_c              # setpoint at this sample, degC
