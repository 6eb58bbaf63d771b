"""LearnSEES on continuous states (5.2-5.4): Q network on the penalized reward, learned cost models
(representer GP, mean/variance ensemble, classifier ensemble), CEM over continuous actions."""
