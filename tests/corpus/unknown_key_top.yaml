name: unknown_key_top
chain: right
waypiont:
  - position: [0.40, -0.25, 1.05]
