# split name -> log ids (data.<domain>.train_split / val_split name a key, or a log-list file)
train: [drive1]
val: [drive2]
