# For an L7 gRPC proxy (ingress controller, mesh, gateway): it balances per call. An L4
# balancer on this virtual IP would pin each client channel to one pod.
apiVersion: v1
kind: Service
metadata:
  name: {{ include "isochron.fullname" . }}
  labels:
    {{- include "isochron.labels" . | nindent 4 }}
  {{- with .Values.service.annotations }}
  annotations:
    {{- toYaml . | nindent 4 }}
  {{- end }}
spec:
  type: {{ .Values.service.type }}
  selector:
    {{- include "isochron.selectorLabels" . | nindent 4 }}
  ports:
    - name: grpc
      port: {{ .Values.service.port }}
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
    {{- if .Values.server.metricsPort }}
    - name: metrics
      port: {{ .Values.service.metricsPort }}
      targetPort: metrics
      protocol: TCP
      appProtocol: http
    {{- end }}
