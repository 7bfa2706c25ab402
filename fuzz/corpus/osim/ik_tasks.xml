<?xml version="1.0"?>
<IKTaskSet name="t"><objects>
  <IKMarkerTask name="A"><apply>true</apply><weight>2</weight></IKMarkerTask>
  <IKCoordinateTask name="knee"><weight>1</weight><value_type>manual_value</value_type><value>0.5</value></IKCoordinateTask>
</objects></IKTaskSet>
