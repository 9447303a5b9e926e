# yaml-language-server: $schema=protocol.schema.json
# A three-minute demonstration of the whole participant path: one 20 s drive per condition, the
# block survey after each, a short final survey. Anyone with the link can enter (anonymous entry).
#
# Method parameters: calibrated for the shipped driving model (task prior v2, 100k steps) to ask about 4
# questions per 20 s drive each, with `interject calibrate --protocol study_protocols/demo.yaml --target-queries 4`
# (analysis/results/driving/README.md). Recalibrate whenever the model changes.
schema_version: 1
slug: demo
title: Interject demo
description: One short episode per condition (about 3 minutes in all), for trying the platform.
environment: highway

conditions:
  - {id: ours, method: evoi, c: 0.0143301, beta: 10, repeat_rule: exclude}
  - {id: uncertainty, method: uncertainty, threshold: 0.0964662, beta: 10, repeat_rule: exclude}
  - {id: random, method: random, p: 0.1875, beta: 10, repeat_rule: exclude}

episodes:
  per_condition: 1
  duration_s: 20        # [s] simulated
  seeds: [1]
  countdown_s: 3        # [s]

counterbalancing:
  scheme: latin_square
  release_inactive_after_s: 600   # [s]

entry:
  prolific: true
  prolific_study_id: interject-demo   # the STUDY_ID its Prolific links must carry (a real study: its Prolific id)
  links: true
  anonymous: true

consent:
  text: |
    This is a demonstration of Interject. You will ride along with three simulated cars for twenty
    seconds each and answer the questions they ask. Your answers are stored in this server's database.
  agree_label: Start the demo

pre_survey:
  title: Your driving preferences
  items:
    - id: preferred_lane
      kind: choice
      text: Which lane do you prefer?
      options:
        - {value: "0", label: Leftmost lane}
        - {value: "1", label: Second lane from the left}
        - {value: "2", label: Second lane from the right}
        - {value: "3", label: Rightmost lane}
    - {id: preferred_speed_m_s, kind: number, text: "What speed do you prefer?", min: 20, max: 30, unit: m/s}
    - id: priority
      kind: choice
      text: Which matters more to you?
      options:
        - {value: lane, label: My preferred lane}
        - {value: speed, label: My preferred speed}

block_survey:
  title: About this car
  items:
    - {id: important_points, kind: likert, text: The car asked questions at the important decision points.}
    - {id: reasonable_options, kind: likert, text: The questions included choices between reasonable options.}
    - {id: intelligent_questions, kind: likert, text: "Overall, the questions seemed intelligently timed and picked."}
    - {id: adapted_well, kind: likert, text: "Over time, the car adapted to my driving preferences."}
    - {id: drove_well, kind: likert, text: "Overall, the car drove in the way I wanted."}

final_survey:
  title: One last question
  items:
    - {id: comments, kind: text, text: "Any comments? (optional)", required: false}

completion:
  message: That was the demo. Thank you!
  code: DEMO
