# yaml-language-server: $schema=protocol.schema.json
# The driving user study of the paper (Sec. IV-B, Table I): within-subject, every participant drives
# 5 episodes of 40 s with each of the three methods, in a counterbalanced order, and rates each block
# on the five 7-point Likert items. Check it with `interject protocol validate FILE`.
#
# The paper's method parameters (Ours c = 0.05, Uncertainty 46, Random p = 0.2, beta 10) are on its Q
# scale; the ones below are calibrated for the shipped driving model (task prior v2, 100k steps) so that
# every method asks about 8 questions per 40 s drive averaged over a block (the belief carried from drive to
# drive, as in the study), as in the paper's Table I, with
#   interject calibrate --protocol study_protocols/paper_driving_study.yaml --target-queries 8 \
#       --teacher beta=5,mistake=0.1 --episodes 12 --tolerance 0.05
# (simulated participants as `interject bots` answers, imperfect: see analysis/results/driving/README.md).
# Uncertainty, whose questions vary most between participants, was then recalibrated with 40 simulated
# participants (`--condition uncertainty --episodes 40 --bracket 0.041,0.164`): 8.71 questions per drive at
# 0.082, 3.57 at 0.116; its threshold is interpolated between the two on a log scale (the bisection's next
# steps would have taken another hour). Recalibrate when the model changes.
schema_version: 1
slug: paper-driving-study
title: Teaching a self-driving car your preferences
description: >-
  Replication of the driving user study of "Active Reward Learning from Online Preferences" (Myers, Biyik,
  Sadigh): 3 conditions x 5 episodes of 40 s, seeds 1..5 in every condition in a balanced (Latin square)
  order, 5 s countdown.
environment: highway

conditions:
  - id: ours
    method: evoi
    c: 0.000421697     # EVOI threshold (units of Q): 7.95 simulated queries per drive over a block
    beta: 10            # precision of the robot's Boltzmann model of the person (Eq. 1)
    repeat_rule: exclude
  - id: uncertainty
    method: uncertainty
    threshold: 0.085992  # posterior variance of Q(s, a*) (units of Q^2): 8 queries per drive over a block, interpolated
    beta: 10
    repeat_rule: exclude
  - id: random
    method: random
    p: 0.203125         # query probability per 1 Hz decision: 7.93 queries per drive over a block
    beta: 10
    repeat_rule: exclude

episodes:
  per_condition: 5
  duration_s: 40        # [s] simulated; 15 Hz simulation, 1 Hz decisions
  seeds: [1, 2, 3, 4, 5]  # the same five scenarios in every condition
  order: latin_square   # each scenario equally often at each drive position: position and scenario unconfounded
  countdown_s: 5        # [s] before each episode, as in the original interface

counterbalancing:
  scheme: all_orders    # 6 orders of 3 conditions, balanced over completed participants
  release_inactive_after_s: 1800   # [s] a participant idle this long is a drop-out; their slot is freed

entry:
  prolific: true
  prolific_study_id: paper-driving-study   # replace with your Prolific study id: links must carry it as STUDY_ID
  links: true
  anonymous: false

block_label: "Car {letter}"

consent:
  title: Consent to take part
  text: |
    This study is part of research on how robots can learn what people prefer by asking them questions.
    You will watch a simulated car drive on a highway. Now and then the car will pause and ask which of
    two manoeuvres you prefer. Afterwards you will answer a few questions about each car.

    The study takes about 20 minutes. Your answers, your response times and the car's driving are stored
    under a pseudonymous id; we do not store your name. You may stop at any time by closing this window.
    (Researchers: replace this text with the wording your ethics approval requires.)
  agree_label: I have read this and agree to take part
  decline_label: I do not want to take part
  declined_message: You chose not to take part. Thank you for your time; you can close this window.

instructions:
  - title: What you will do
    text: |
      You will ride along with three cars in turn (Car A, Car B and Car C), five short drives each.
      Each car tries to learn how you like to drive. When a car asks a question, the drive pauses and
      you see two options: pick the one you prefer. Answer according to the preferences you give on
      the next page, and answer consistently.

pre_survey:
  title: About you and your driving preferences
  items:
    - id: gender
      kind: choice
      text: Gender
      options:
        - {value: female, label: Female}
        - {value: male, label: Male}
        - {value: non_binary, label: Non-binary}
        - {value: undisclosed, label: Prefer not to say}
    - id: preferred_lane
      kind: choice
      text: Which lane do you prefer to drive in on a four-lane highway?
      options:
        - {value: "0", label: Leftmost lane}
        - {value: "1", label: Second lane from the left}
        - {value: "2", label: Second lane from the right}
        - {value: "3", label: Rightmost lane}
    - id: preferred_speed_m_s
      kind: number
      text: What speed do you prefer to drive at?
      min: 20
      max: 30
      unit: m/s
    - id: priority
      kind: choice
      text: Which matters more to you?
      options:
        - {value: lane, label: Staying in my preferred lane}
        - {value: speed, label: Driving at my preferred speed}

block_survey:
  title: About this car
  intro: How much do you agree with each statement about the car you just rode with?
  items:
    - {id: important_points, kind: likert, points: 7, text: The car asked questions at the important decision points.}
    - {id: reasonable_options, kind: likert, points: 7, text: The questions included choices between reasonable options.}
    - {id: intelligent_questions, kind: likert, points: 7, text: "Overall, the questions seemed intelligently timed and picked."}
    - {id: adapted_well, kind: likert, points: 7, text: "Over time, the car adapted to my driving preferences."}
    - {id: drove_well, kind: likert, points: 7, text: "Overall, the car drove in the way I wanted."}

final_survey:
  title: Last questions
  items:
    - id: preferred_car
      kind: choice
      text: Which car would you most like to ride with again?
      options:
        - {value: a, label: Car A}
        - {value: b, label: Car B}
        - {value: c, label: Car C}
        - {value: none, label: No preference}
    - id: comments
      kind: text
      text: Anything else you would like to tell us? (optional)
      required: false
      max_length: 2000

attention_check:
  text: "To show that you are reading, please select 'Somewhat agree' for this statement."
  points: 7
  expected: 5
  after_block: 2

practice:
  duration_s: 20        # [s]
  seed: 1000            # a scenario not used in the study
  condition: {id: practice, method: random, p: 0.3, beta: 10}
  title: Practice drive
  text: This drive is for practice. Get to know the view and how to answer the car's questions.

query_timeout:
  timeout_s: null       # wait for the answer; the simulation is paused while a question is open
  on_timeout: act

completion:
  message: Thank you! Your answers are saved. Use the code below to confirm your participation.
  code: INTERJECT-DRIVE
