# The physical lab: every process is a Zenoh client of the lab router (`cograsp bus router`, or zenohd with its
# config), scouting off, over mutual TLS; the router's access control lets each process publish only its own keys.
# Replace the router address with your lab's; certificates and access: docs/deploy.md, "Lab certificates and
# access control".
type: lab
fleet: lab
zenoh:
  mode: client
  routers: [tls/cograsp-router.lab:7447]
  lease: 1.0    # [s] a hung driver or runtime is declared gone after this
  retry: 0.5
  tls:
    root_ca_certificate: certs/ca.pem   # the lab CA (relative to this file)
    certificates: certs                 # <identity>.pem and <identity>.key per process: runtime, mocap, robot1-base, ...
  access:
    operators: [operator]               # people's tools (cograsp bus, cograsp run command) use operator.pem
    estop: [runtime, operator]          # may latch and release the e-stop
    command: [operator]                 # may send resume and abort
robots_config: dingo_gen3lite
safety: {setpoint_timeout: 0.1, watchdog_period: 0.01, mocap_timeout: 0.1}
status_rate: 10.0
robots:
  - name: robot1
    base: {namespace: dingo1, mocap_body: dingo1}
    arm: {address: 192.168.1.10, port: 10000, credentials_env: KINOVA1_CREDENTIALS}
  - name: robot2
    base: {namespace: dingo2, mocap_body: dingo2}
    arm: {address: 192.168.1.11, port: 10000, credentials_env: KINOVA2_CREDENTIALS}
mocap:
  system: vicon
  hostname: vicon.lab
  unit_scale: 1.0     # the motioncapture Vicon backend already reports metres; set 0.001 for a system in mm
  bodies: [dingo1, dingo2, object]
