# OPC UA tag map of the DCS gateway (hrsg_dcs_gateway.tagmap; docs/dcs.md).
#
# The signal names and units are those of the DCS historian tag map config/dcs_tags.yaml (the
# same plant, read live instead of from an export). The tag names are those of OUR virtual DCS
# (hrsg dcs-sim, synthetic data); for a real DCS server copy this file and map its node ids.
#
# namespace_uri: the server namespace of every `node` below (its index is looked up at connect)
# node:   the string identifier of the variable (NodeId "ns=<index of namespace_uri>;s=<node>")
# unit:   engineering unit of the value on the server: temperatures degC, degF, K; flows kg/s,
#         t/h, kg/h; "%" of valve range (valve signals; -> kg/s via valve.u_max_kg_s of
#         config/plant.yaml); d6 degC/s, K/s; d3 K*kg/s
# range:  [lo, hi] in OUR unit of the signal (degC, kg/s, ...); outside -> invalid sample
namespace_uri: "urn:hrsg-ftc:virtual-dcs"
staleness_s: 3.0          # a value whose SOURCE timestamp is older than this is invalid
measurements:             # -> /hrsg/measurement; every signal below is required but x2_c
  TI-501:
    node: "TI-501.PV"
    signal: x1_c
    unit: degC
    description: final superheater outlet steam temperature
    range: [300.0, 650.0]
  FI-101:
    node: "FI-101.PV"
    signal: d1
    unit: t/h
    description: GT fuel flow
    range: [0.0, 100.0]
  FI-201:
    node: "FI-201.PV"
    signal: d2
    unit: kg/s
    description: desuperheater inlet steam flow
    range: [0.0, 200.0]
  XI-301:
    node: "XI-301.PV"
    signal: d3
    unit: K*kg/s
    description: metal heat-storage term (DCS calculation block)
    range: [-5000.0, 5000.0]
  TT-502:                 # optional: the attemperator-outlet (x2) transmitter, where the plant
    node: "TT-502.PV"     # has one. A bad or stale value -> x2_c NaN for that sample (WARN);
    signal: x2_c          # it never blocks the handover. if_present: the server may lack the
    unit: degC            # node (a plant without it; the virtual DCS serves it only with
    if_present: true      # sensor.x2_measured: true): then x2_c is NaN. A site whose plant has
    description: attemperator (desuperheater) outlet steam temperature   # it drops if_present;
    range: [100.0, 650.0] # one without it drops the whole entry (docs/dcs.md "x2 transmitter")
  TI-401:
    node: "TI-401.PV"
    signal: d4
    unit: degC
    description: desuperheater inlet steam temperature
    range: [200.0, 650.0]
  TI-402:
    node: "TI-402.PV"
    signal: d5
    unit: degC
    description: spray water temperature
    range: [20.0, 350.0]
  TI-401.ROC:
    node: "TI-401.ROC"
    signal: d6
    unit: degC/s
    description: rate of change of TI-401 (DCS calculation block)
    range: [-5.0, 5.0]
  FI-202:
    node: "FI-202.PV"
    signal: d7
    unit: kg/s
    description: desuperheater outlet steam flow
    range: [0.0, 200.0]
  FC-601.OUT:
    node: "FC-601.OUT"
    signal: u_cmd_kg_s
    unit: "%"
    description: spray valve block output (what the valve is told), % of valve range
    range: [0.0, 8.0]
  ZI-601:
    node: "ZI-601.PV"
    signal: valve_pos_kg_s
    unit: "%"
    description: spray valve position feedback, % of valve range
    range: [0.0, 8.0]
block:                    # the spray valve block (RCas/ROut) the gateway hands over with
  pid_output:   {node: "FC-601.PID_OUT", unit: "%"}       # the DCS PID's own output (read)
  mode:         {node: "FC-601.Mode"}                      # String LOCAL | REMOTE (read)
  permissive:   {node: "FC-601.RemotePermissive"}          # Boolean, operator-owned (read)
  setpoint:     {node: "TIC-501.SP", unit: degC}           # operator setpoint (read)
  remote_out:   {node: "FC-601.RemoteOut", unit: "%"}      # written in active mode only
  heartbeat:    {node: "FC-601.Heartbeat"}                 # UInt32, written in active mode only
advisory:                 # written in both modes (never acted on by the DCS)
  valve_recommendation: {node: "Advisory.ValveRecommendation", unit: "%"}
  phi_hat:              {node: "Advisory.PhiHat"}          # estimated valve fault, 0..1
  x2_hat:               {node: "Advisory.X2Hat", unit: degC}
  health:               {node: "Advisory.Health"}          # Int32: 0 OK, 1 WARN, 2 ERROR
  # optional (hrsg gateway --diagnosis): the valve diagnosis's verdict
  valve_class:          {node: "Advisory.ValveClass"}      # Int32: -1 no verdict, 0 healthy,
                        # 1 loss of effectiveness, 2 passing valve, 3 stuck, 4 x1 sensor fault,
                        # 5 unknown, 6 model mismatch, 7 stiction
                        # (hrsg_dcs_gateway.advisory.VALVE_CLASS_CODES)
  valve_leak:           {node: "Advisory.ValveLeak", unit: "%"}   # estimated passing flow
  valve_stiction:       {node: "Advisory.ValveStiction", unit: "%"}   # estimated stiction S, % of range
