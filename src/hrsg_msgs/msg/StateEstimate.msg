# Sliding mode observer output (paper eq. 3).
std_msgs/Header header
uint64 sample_index
float64 x1_hat_c              # estimated outlet steam temperature, degC
float64 x2_hat_c              # estimated attemperator steam temperature (unmeasured state), degC
float64 e1_c                  # output error e1 = x1_meas - x1_hat at t_k after propagating eq. 3 over [t_k-1, t_k), degC
float64 phi_hat_used          # fault estimate the observer used for this step, 0..1
bool valid                    # false if the sample was rejected and the estimate only held
