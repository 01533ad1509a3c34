# Online PINN fault estimate (paper eq. 4-6).
std_msgs/Header header
uint64 sample_index
float64 phi_hat               # estimated loss of effectiveness, in (0, 1)
float64 confidence            # 0..1, how well excitation supports phi_hat (0: never excited)
bool learning_active          # true if a gradient step was taken at this sample (excitation gate open)
float64 loss                  # physics loss of the last update (NaN if none)
float64 excitation_kg_s       # spray command level used by the excitation gate, kg/s
uint8 STATUS_OK=0
uint8 STATUS_HOLD=1           # no excitation: estimate held
uint8 STATUS_RESTORED=2       # divergence detected, last good weights restored
uint8 STATUS_INVALID_INPUT=3  # input sample rejected
uint8 status
