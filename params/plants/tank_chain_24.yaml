# The N-tank chain of params/plants/tank_chain.yaml with N = 24 and a sensor fault channel on
# every tank (tank1.sensor .. tank24.sensor): the plant of the structured design at scale
# (params/scenarios/tank_chain_decentralized.yaml). Every other field has its default for
# this N (pumps at both ends, T_base = 25 ms, multiples 1, 2, 3 cycled).
plant:
  kind: tank_chain
  tanks: 24
  faults:
    sensor: {gain: 2.5}
