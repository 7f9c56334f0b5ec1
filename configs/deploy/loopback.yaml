# Everything on one machine (the runtime, the drivers or the twin, tools): Zenoh peers on tcp/127.0.0.1 only,
# scouting off. Each process named here listens on its own port and connects to all the others.
type: loopback
fleet: local
zenoh:
  mode: peer
  endpoints:
    runtime: tcp/127.0.0.1:7447
    mocap: tcp/127.0.0.1:7448
    robot1/base: tcp/127.0.0.1:7449
    robot1/arm: tcp/127.0.0.1:7450
    robot2/base: tcp/127.0.0.1:7451
    robot2/arm: tcp/127.0.0.1:7452
    twin: tcp/127.0.0.1:7453
  lease: 2.0    # [s] a hung peer is declared gone after this; a killed one at once
  retry: 0.05   # [s] first retry period towards a peer not up yet
robots_config: dingo_gen3lite   # base limits (configs/robots/)
safety: {setpoint_timeout: 0.1, watchdog_period: 0.01, mocap_timeout: 0.1}
status_rate: 10.0   # [Hz]
robots:
  - name: robot1
    base: {namespace: dingo1, mocap_body: dingo1, rate: 50.0, position_gain: 2.0, yaw_gain: 2.0,
           max_yaw_rate: 4.0, max_yaw_accel: 2.0}
    arm: {address: 127.0.0.1, port: 10000, max_linear_speed: 0.3, max_angular_speed: 1.0}
  - name: robot2
    base: {namespace: dingo2, mocap_body: dingo2, rate: 50.0, position_gain: 2.0, yaw_gain: 2.0,
           max_yaw_rate: 4.0, max_yaw_accel: 2.0}
    arm: {address: 127.0.0.1, port: 10001, max_linear_speed: 0.3, max_angular_speed: 1.0}
mocap:
  system: mock   # motioncapture's offline backend: fixed bodies at the poses below, 120 Hz
  bodies: [dingo1, dingo2, object]
  options:
    frequency: "120"
    rigid_bodies: "dingo1(1.0,2.0,0.1,1,0,0,0);dingo2(3.0,2.0,0.1,1,0,0,0);object(2.0,2.0,0.45,1,0,0,0)"
