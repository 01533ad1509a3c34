# SYNTHETIC: true coefficients of the simulated plant
synthetic: true
generator: python -m hrsg_bringup.tools.make_commissioning --seed 7
base_plant_yaml: config/plant.yaml
'true':
  K1: 295.36
  K2: 0.00019
  K3: 0.0017666666666666668
  m_in_kg: 279.0
factors_vs_base:
  K1: 1.04
  K2: 0.95
  K3: 1.06
  m_in_kg: 0.93
base:
  K1: 284.0
  K2: 0.0002
  K3: 0.0016666666666666668
  m_in_kg: 300.0
