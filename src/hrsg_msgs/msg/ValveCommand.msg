# Spray valve command from the controller (paper eq. 7 or the PID baseline).
std_msgs/Header header
uint64 sample_index           # the measurement sample this command answers
float64 u_kg_s                # commanded spray flow after clamping and rate limit, kg/s (0..u_max)
float64 v_unclamped_kg_s      # controller output before clamp/rate limit, kg/s (SMC: v/(1-phi_hat+eps))
float64 phi_hat_used          # fault estimate used for compensation, 0..1
string mode                   # controller mode, e.g. smc, smc-oracle, pid, pi, hold, fallback-pi, fixed
bool saturated                # true if clamped at 0 or u_max, or rate-limited
bool shadow                   # true if this is a recommendation only (shadow mode), not applied
