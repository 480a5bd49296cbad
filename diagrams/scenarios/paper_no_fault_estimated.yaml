# The paper's no-fault case with paper_estimated.yaml's settings: the no-false-alarm campaign
# (auv-drake sweep this file --seeds 0-99).
name: paper_no_fault_estimated
description: "Paper Sec. IV without the fault; estimator, fault-aware observer and allocation on"
faults: []
effectiveness_estimator:
  enabled: true
observer_uses_estimated_effectiveness: true
allocation_kind: fault_aware
