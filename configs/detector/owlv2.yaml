# The paper's OWLv2; a hub id (needs the weights in the local cache offline) or a save_pretrained folder.
name: owlv2
model: google/owlv2-base-patch16-ensemble
score_threshold: 0.2
