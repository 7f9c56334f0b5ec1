# small_data.yaml with each training situation taken as it is or mirrored across a line of constant y, a coin toss
# per epoch (train.augment: mirror_y, learning/train/augment.py: a symmetry of the labels here).
name: mirror_y
model:
  embedding_size: 44          # d
  hidden: 32                  # width of the MLP heads and Bi-GRUs (64 ranked 4x slower at m = 450: bench/ranking.py)
  set_features: 128           # pooled Bi-GRU output per set (object vertices, grasp configurations)
  map_features: 128           # map encoder output
  map_encoder: small_cnn      # small_cnn (trained from scratch) or resnet18 (torchvision layer names)
  map_weights: null           # resnet18 only: a torchvision-layout state dict (.pt); then only its fc head trains
train:
  batch_size: 4               # situations per step (37 in the paper: with 25 training situations that is one step an epoch)
  epochs: 120
  alpha: 1.10                 # K = alpha * max |DC| per situation (eq. 5)
  tau: 6.15e-2                # sigmoid sharpness (eq. 3)
  optimizer: adamw
  learning_rate: 2.61e-4
  weight_decay: 1.0e-4
  scheduler: {factor: 0.3741, patience: 10}  # ReduceLROnPlateau on the validation loss
  split: {train: 0.7, validation: 0.2, test: 0.1}   # by situation
  seed: 0
  threads: 1                  # torch CPU threads: on a shared 2-core box 2 threads ran 14x slower than 1
  augment: mirror_y           # none or mirror_y
