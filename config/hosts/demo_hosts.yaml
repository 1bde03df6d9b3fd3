# make demo-hosts (issue 15): the barge surge decay with each computer role on a host of its
# own (a Linux network namespace, reathm_bringup.lab_hosts), under link conditions.
# Read by reathm-demo-hosts (ROS 2 parameter YAML, like every config file of the project).
#
# switch: bridge = a kernel bridge joins the hosts (the plain network); relay = the project's
# own Ethernet relay (reathm_bringup.link_relay) does, applying `policies` to the frames each
# named host SENDS (LINK:delay=s,jitter=s,loss=probability; tc netem is not available here)
# and `cut` (the link down for `seconds`, `after_release` s after the platform's release).
reathm_demo_hosts:
  ros__parameters:
    hosts:
      graph: ../graphs/barge_surge_decay.yaml
      # Run by `make demo-hosts`, in this order. The added delay is judged on the hop that
      # crosses the delayed link (w_I, numerical -> control) against relay_none, the same
      # relay forwarding without a condition; the end-to-end rise is reported beside it: on
      # this shared 2-core machine the other hops' CPU contention moved it by -6 to +4 ms
      # between runs while the w_I hop's rise stayed within 10.2-10.8 ms.
      conditions: [none, relay_none, delay_10ms_numerical, loss_10pct, cut_numerical]
      # Every condition this file defines (reathm-demo-hosts --conditions a,b picks others).
      available: [none, relay_none, delay_1ms_numerical, delay_5ms_numerical,
                  delay_10ms_numerical, jitter_numerical, loss_1pct, loss_10pct, cut_numerical]
      seed: 1                         # of the relay's loss and jitter draws
      # SCHED_FIFO priority of the relay: the network is not one of the computers, and the
      # loop's nodes run at 30-40 (config/graphs/barge_surge_decay.yaml).
      relay_realtime_priority: 45
      none:
        description: the plain network, a kernel bridge
        switch: bridge
      relay_none:
        description: the relay forwarding without a condition (its own cost)
        switch: relay
      delay_1ms_numerical:
        description: 1 ms added on the numerical host's link
        switch: relay
        policies: ["numerical:delay=0.001"]
      delay_5ms_numerical:
        description: 5 ms added on the numerical host's link
        switch: relay
        policies: ["numerical:delay=0.005"]
      delay_10ms_numerical:
        description: 10 ms added on the numerical host's link
        switch: relay
        policies: ["numerical:delay=0.010"]
      jitter_numerical:
        description: 5 ms +- 2 ms (uniform, in order) on the numerical host's link
        switch: relay
        policies: ["numerical:delay=0.005,jitter=0.002"]
      loss_1pct:
        description: 1 % of the frames every host sends lost
        switch: relay
        policies: ["simulator:loss=0.01", "numerical:loss=0.01", "control:loss=0.01",
                   "positioning:loss=0.01"]
      loss_10pct:
        description: 10 % of the frames every host sends lost
        switch: relay
        policies: ["simulator:loss=0.10", "numerical:loss=0.10", "control:loss=0.10",
                   "positioning:loss=0.10"]
      cut_numerical:
        description: the numerical host's link down for 2 s, then back
        switch: relay
        cut:
          link: numerical
          after_release: 10.0         # s
          seconds: 2.0                # s
