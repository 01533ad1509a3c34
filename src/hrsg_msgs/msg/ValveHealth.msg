# Valve and outlet-sensor diagnosis of one sample (hrsg_diagnosis, beyond the paper).
std_msgs/Header header
uint64 sample_index
string fault_class                  # healthy | loss_of_effectiveness | passing_valve | stuck | sensor_fault_x1 | unknown | model_mismatch | stiction
float64 class_confidence            # 0..1, how sure the isolation is of fault_class
uint8 LEVEL_OK=0
uint8 LEVEL_WARN=1
uint8 LEVEL_ERROR=2
uint8 level                         # alarm level (diagnostic_msgs/DiagnosticStatus levels)
bool judged                         # false: not enough valid data to judge (start-up, gap, bad input)
float64 phi_hat                     # loss of effectiveness of the two-parameter model, dimensionless
float64 phi_std                     # its standard deviation (RLS covariance), dimensionless
float64 phi_confidence              # 0..1, how well the recent data let phi be seen (valve spraying)
float64 leak_hat_kg_s               # additive leak (passing valve) flow, kg/s
float64 leak_std_kg_s               # its standard deviation, kg/s
float64 leak_confidence             # 0..1, how well the recent data let the leak be seen (valve closed / low)
float64 observer_leak_kg_s          # additive spray the observer uses at the next sample, kg/s (>= 0)
float64 x1_residual_c               # one-step model residual of the outlet temperature, degC
float64 degradation_rate_per_h      # trend of phi_hat, 1/h (NaN: no trend yet)
float64 degradation_rate_std_per_h  # its standard error, 1/h
float64 time_to_threshold_h         # projected time until the maintenance threshold, h (NaN: none; inf: not approaching)
float64 time_to_threshold_low_h     # lower end of its band, h
float64 time_to_threshold_high_h    # upper end of its band, h
string message                      # what the operator reads
float64 stiction_s_pct              # valve stiction S (deadband + stickband), % of range (NaN: none found)
float64 stiction_s_std_pct          # its standard deviation, % of range
float64 stiction_j_pct              # slip jump J, % of range (NaN: none found)
float64 stiction_confidence         # 0..1; 0: no stiction seen
