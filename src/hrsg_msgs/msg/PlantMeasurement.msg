# What a DCS gives the fault-tolerant controller at one sample (paper eq. 1-2 inputs).
# Real plant data and synthetic simulator data use the same message; the `source` field says which.
std_msgs/Header header        # stamp = sample time (sim time under use_sim_time)
uint64 sample_index           # k, sample number since start; t_s = k * dt_s
float64 t_s                   # sample time in seconds since scenario start
float64 dt_s                  # sample period in seconds
float64 x1_c                  # outlet (final) steam temperature, measured, degC (y = x1)
float64 d1_kg_s               # d1: fuel flow rate, kg/s
float64 d2_kg_s               # d2: desuperheater inlet steam flow, kg/s
float64 d3_k_kg_s             # d3: metal heat-storage term (metal-temperature derivative, steam-equivalent), K*kg/s
float64 d4_c                  # d4: desuperheater inlet steam temperature, degC
float64 d5_c                  # d5: spray water temperature, degC
float64 d6_c_s                # d6: derivative of desuperheater inlet steam temperature, degC/s
float64 d7_kg_s               # d7: desuperheater outlet steam flow, kg/s
float64 u_cmd_kg_s            # spray command the valve received for the interval ending at this sample, kg/s
float64 valve_pos_kg_s        # measured valve position as spray-flow equivalent, kg/s (NaN if unknown)
bool valve_pos_valid          # true when valve_pos_kg_s carries a real position reading
float64 setpoint_c            # outlet setpoint in force at this sample, degC, from the source (simulator schedule,
                              # DCS tag TIC-501.SP, historian column); NaN if the source has none. Schema 2
                              # (bags of schema 1 lack it: read as NaN, hrsg_bags.schemas)
float64 x2_c                  # attemperator (desuperheater) outlet temperature, measured, degC; NaN where the
                              # plant has no such transmitter or its reading is not valid. Schema 3 (older
                              # bags lack it: read as NaN)
uint8 SOURCE_SIMULATOR=0      # synthetic, from hrsg_plant_sim
uint8 SOURCE_DCS_LOG=1        # replayed historian export
uint8 SOURCE_BAG=2            # replayed bag
uint8 SOURCE_LIVE=3           # live DCS gateway
uint8 source
