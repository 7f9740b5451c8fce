preset: tulip_base
epochs: 3
lr: 5.0e-4
low: [16, 1024]
name: 'x'
